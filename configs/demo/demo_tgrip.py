# Demo, stage 2: TGRIP (semantic head + cosine loss) initialised from the demo baseline, with the
# tiny random-init teacher (configs/_base_/teachers/tiny.py, 32-d). `make demo` runs it; by hand,
# after demo_baseline.py:
#     python tools/create_semantic_gt.py configs/demo/demo_tgrip.py --workers 2   # teacher cache
#     python tools/train.py configs/demo/demo_tgrip.py   # loads work_dirs/demo_baseline/stage1.pth
#     python tools/test.py configs/demo/demo_tgrip.py \
#         work_dirs/demo_tgrip/best_bev_vpq_epoch_N.pth
#
# What it shows: the paper's two-stage recipe and the semantic-teacher path end to end: crops of
# every annotated vehicle -> teacher embeddings -> the fp16 semantic cache (same config file for
# cache and training) -> the semantic-GT transform (index map + embedding table) -> the semantic
# head and SemanticCosineLoss under the uncertainty weighting -> stage-1 initialisation with
# fresh loss weights and head -> inference without the head -> IoU / VPQ.
# What it cannot show: any benefit of semantic supervision. The teacher is RANDOMLY INITIALISED
# and carries no semantics (it only exercises the machinery offline); the data are tiny and
# synthetic; stage 2 is 72 more iterations, so any change of IoU / VPQ against stage 1 is
# training noise and the extra iterations, not semantics. Real teachers: configs/tgrip_*.py.
_base_ = ['../_base_/datasets/nus_bev_demo.py', '../_base_/models/tgrip_tiny.py',
          '../_base_/schedules/demo_cpu.py', '../_base_/teachers/tiny.py']

# the semantic head's width and the transform's teacher / cache follow `semantic_teacher` and
# `semantic_cache` (late-bound by the tools: tgrip/utils/semantic_refs.py)
model = dict(bev_grid=_base_.bev_grid, postprocess=dict(nms_kernel=_base_.nms_kernel),
             semantic_head=_base_.semantic_head)

# as demo_baseline.py (no BEV rigid augmentation), plus the teacher targets of the present frame
train_pipeline = [
    *[t for t in _base_.train_pipeline if t['type'] not in ('BEVRigidAug', 'PackBEVInputs')],
    dict(type='LoadSemanticTargets'),
    dict(type='PackBEVInputs'),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

# Stage 2 at a tenth of stage 1's max lr (as the paper: 3e-4 -> 3e-5), 4 epochs = 72 iterations.
max_epochs = 4
lr = 3e-4
optim_wrapper = dict(optimizer=dict(lr=lr))
param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs, val_interval=2)
default_hooks = dict(checkpoint=dict(interval=2))

stage1_config = 'configs/demo/demo_baseline.py'
load_from = 'work_dirs/demo_baseline/stage1.pth'
