# Demo, stage 1: the baseline (tiny TGRIP, no semantic head) on the generated demo dataroot, on a
# CPU in about 1-2 minutes. `make demo` runs it after building the data; by hand:
#     python tools/make_demo_data.py --out data/demo --scenes 7 --skip-existing
#     python tools/create_data.py --data-root data/demo --version v1.0-mini
#     python tools/train.py configs/demo/demo_baseline.py   # -> work_dirs/demo_baseline/stage1.pth
#     python tools/test.py configs/demo/demo_baseline.py work_dirs/demo_baseline/stage1.pth
#
# What it shows: the whole stack runs end to end on nuScenes-format data: devkit -> infos ->
# windows -> images, augmentation and BEV targets -> tiny EfficientViT-b0 / BEVFormer (one
# 32-channel attention head: _base_/models/tgrip_demo.py) / PredFormer / pyramid model ->
# Kendall-weighted losses -> OneCycle AdamW with clipping -> post-processing -> pooled IoU / VPQ
# -> best checkpoint by bev/vpq -> the published stage1.pth that stage 2 (demo_tgrip.py) loads.
# What it cannot show: paper-level numbers. 6 training scenes (36 windows), a randomly
# initialised 2.4 M-parameter network, 80x80 cells of 1 m and 108 iterations give an IoU of
# roughly 0.3-0.4 and a VPQ of a few percent on the held-out scene; the paper trains 152 M
# parameters for 70 epochs of nuScenes on GPUs. The BEV rigid augmentation is left out here:
# with so few iterations it only slows learning (measured: IoU 0.11 with it vs 0.35 without, at
# ~250 its).
_base_ = ['../_base_/datasets/nus_bev_demo.py', '../_base_/models/tgrip_demo.py',
          '../_base_/schedules/demo_cpu.py']

train_pipeline = [t for t in _base_.train_pipeline if t['type'] != 'BEVRigidAug']
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

# 3 epochs of 36 windows at batch 1 = 108 iterations, max lr 3e-3 (schedule shape: demo_cpu.py).
# Until 2026-12-20 the demo had 3 training scenes and ran 6 epochs of 18 windows: the same
# iterations over twice the scenes raised the stage-2 held-out top-1 (README, "Semantic metrics").
max_epochs = 3
lr = 3e-3
optim_wrapper = dict(optimizer=dict(lr=lr))
param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
# Validated once, at the end, and stage 2 starts from the last weights: the demo's validation
# scene is also the scene it reports, so picking the best of several checkpoints on it would
# select on the test data (session 5's demo did: epoch 3, VPQ 8.93 / IoU 34.10, over epoch 6,
# 7.68 / 36.38). A checkpoint every epoch (about 2 minutes) is for --resume.
train_cfg = dict(max_epochs=max_epochs, val_interval=max_epochs)
default_hooks = dict(checkpoint=dict(interval=1))

custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth', source='last')]
