# Demo, stage 2: TGRIP from the demo baseline with the MiniLM text-class teacher (`make demo`;
# docs/semantic_teachers.md). Prompt embeddings centred by half their mean (center=0.5).
_base_ = ['../_base_/datasets/nus_bev_demo.py', '../_base_/models/tgrip_demo.py',
          '../_base_/schedules/demo_cpu.py', '../_base_/teachers/minilm_l6.py']
semantic_cache = dict(root='data/demo/semantic_cache')
semantic_teacher = dict(center=0.5)

# a wider head than tgrip_tiny's; backbone, neck and BEV encoder keep stage 1's weights (a step
# then costs about two thirds of a full one, docs/benchmarks.md "Demo settings")
model = dict(semantic_head=dict(_base_.semantic_head, hidden_channels=64, num_blocks=2),
             frozen_modules=('backbone', 'neck', 'bev_encoder'), test_cfg=dict(semantic=True))

# teacher targets on vehicle cells only (the paper's zero background), for training and test
train_pipeline = [
    *[t for t in _base_.train_pipeline if t['type'] not in ('BEVRigidAug', 'PackBEVInputs')],
    dict(type='LoadSemanticTargets'),
    dict(type='PackBEVInputs'),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
test_pipeline = [
    *[t for t in _base_.test_pipeline if t['type'] != 'PackBEVInputs'],
    dict(type='LoadSemanticTargets'),
    dict(type='PackBEVInputs'),
]
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_evaluator = [dict(type='BEVInstanceMetric'), dict(type='BEVSemanticMetric', threshold=None)]

# the trunk at a tenth of stage 1's peak lr, the fresh head and loss weights at stage 1's
max_epochs = 1  # 80 iterations (docs/benchmarks.md, "Demo settings")
lr = 6e-4
optim_wrapper = dict(optimizer=dict(lr=lr), paramwise_cfg=dict(custom_keys={
    'semantic_head': dict(lr_mult=10.0), 'loss_weighting': dict(lr_mult=10.0)}))
param_scheduler = [dict(_base_.one_cycle, type='ParamwiseOneCycleLR', eta_max=lr,
                        end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
default_hooks = dict(checkpoint=dict(interval=1))

stage1_config = 'configs/demo/demo_baseline.py'
load_from = 'work_dirs/demo_baseline/stage1.pth'
