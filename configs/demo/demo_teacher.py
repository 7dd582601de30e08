# Stage 2 (TGRIP) on the generated demo data with the tiny random-init teacher (RANDOM INIT,
# CARRIES NO SEMANTICS: it exercises the teacher pipeline, it teaches nothing). Same tiny model,
# grid and schedule as demo_baseline.py, plus the semantic head (width from the teacher config)
# and the semantic-GT transform. Run from the repository root:
#     python tools/make_demo_data.py --out data/demo
#     python tools/create_data.py --data-root data/demo --version v1.0-mini
#     python tools/train.py configs/demo/demo_baseline.py          # stage 1 -> stage1.pth
#     python tools/create_semantic_gt.py configs/demo/demo_teacher.py --workers 2
#     python tools/train.py configs/demo/demo_teacher.py
#     python tools/benchmark.py --teacher configs/demo/demo_teacher.py
_base_ = ['./demo_baseline.py', '../_base_/teachers/tiny.py']

# semantic head width and the transform's teacher / cache: late-bound from semantic_teacher /
# semantic_cache by the tools (tgrip/utils/semantic_refs.py)
model = dict(semantic_head=_base_.semantic_head)
# present-frame teacher targets right after GenerateBEVTargets: zero background (Algorithm 1),
# vehicles without an embedding masked out of the semantic loss (training only)
train_pipeline = [
    *_base_.train_pipeline[:-1],
    dict(type='LoadSemanticTargets', background='zeros', missing='ignore'),
    _base_.train_pipeline[-1],
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

# initialised from the demo baseline's stage-1 checkpoint
custom_hooks = []
stage1_config = 'configs/demo/demo_baseline.py'
load_from = 'work_dirs/demo_baseline/stage1.pth'
