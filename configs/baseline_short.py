# Stage 1 / the baseline, short range (±15 m at 0.15 m, 200 x 200 cells; the ✗ rows of
# Tables I-III). As baseline_long.py, with the short grid and the authors' short-range
# post-processing (centre NMS kernel 13 instead of 5; both from _base_/ranges/short.py). Writes
# work_dirs/baseline_short/stage1.pth for the stage-2 configs tgrip_*_short.py.
_base_ = ['./_base_/datasets/nus_bev.py', './_base_/ranges/short.py', './_base_/models/tgrip.py',
          './_base_/schedules/onecycle_70e.py', './_base_/default_runtime.py']

custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth')]
