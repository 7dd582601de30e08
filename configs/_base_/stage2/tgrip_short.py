# Stage 2 of the paper's recipe, short range (±15 m at 0.15 m, 200 x 200 cells; centre NMS
# kernel 13), WITHOUT a teacher; otherwise as ./tgrip_long.py (late-bound teacher fields).
_base_ = ['../datasets/nus_bev_short.py', '../models/tgrip.py',
          '../schedules/onecycle_40e_finetune.py', '../default_runtime.py']

model = dict(bev_grid=_base_.bev_grid, postprocess=dict(nms_kernel=_base_.nms_kernel),
             semantic_head=_base_.semantic_head)
train_pipeline = [
    *_base_.train_pipeline[:-1],  # images, augmentation, GenerateBEVTargets
    dict(type='LoadSemanticTargets'),  # teacher, cache_root, embed_dim: late-bound
    _base_.train_pipeline[-1],  # PackBEVInputs
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

stage1_config = 'configs/baseline_short.py'
load_from = 'work_dirs/baseline_short/stage1.pth'
