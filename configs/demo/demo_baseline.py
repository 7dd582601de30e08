# Demo, stage 1: the tiny baseline on the generated demo data (`make demo`;
# docs/data_preparation.md). No BEV rigid augmentation: it slows learning at this length.
_base_ = ['../_base_/datasets/nus_bev_demo.py', '../_base_/models/tgrip_demo.py',
          '../_base_/schedules/demo_cpu.py']

train_pipeline = [t for t in _base_.train_pipeline if t['type'] != 'BEVRigidAug']
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

max_epochs = 2  # 160 iterations over 80 windows
lr = 6e-3  # chosen on the validation scene (docs/benchmarks.md, "Demo settings")
optim_wrapper = dict(optimizer=dict(lr=lr))
param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
# validated on the validation scene after every epoch; stage 2 starts from the best
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
default_hooks = dict(checkpoint=dict(interval=1))

custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth', source='best')]
