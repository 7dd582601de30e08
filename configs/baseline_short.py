# Stage 1 / the baseline, short range (±15 m at 0.15 m, 200 x 200 cells; the ✗ rows of
# Tables I-III). As baseline_long.py, with the short grid and the authors' short-range
# post-processing (centre NMS kernel 13 instead of 5; both from the dataset base). Writes
# work_dirs/baseline_short/stage1.pth for the stage-2 configs tgrip_*_short.py.
_base_ = ['./_base_/datasets/nus_bev_short.py', './_base_/models/tgrip.py',
          './_base_/schedules/onecycle_70e.py', './_base_/default_runtime.py']

model = dict(bev_grid=_base_.bev_grid, postprocess=dict(nms_kernel=_base_.nms_kernel))
custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth')]
