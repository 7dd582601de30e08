# Stage 1, the baseline of Tables I-III, short range.
_base_ = ['./_base_/datasets/nus_bev.py', './_base_/ranges/short.py', './_base_/models/tgrip.py',
          './_base_/schedules/onecycle_70e.py', './_base_/default_runtime.py']

custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth')]
