# Stage 1 of the paper: AdamW, OneCycle to max lr 3e-4, 70 epochs, batch 16 (8 GPUs x 2).
max_epochs = 70
lr = 3e-4

# FiniteOptimWrapper stops at a non-finite loss or gradient (non_finite='skip' skips the step)
optim_wrapper = dict(
    type='FiniteOptimWrapper', constructor='FrozenAwareOptimWrapperConstructor',
    optimizer=dict(type='AdamW', lr=lr, weight_decay=1e-7),
    clip_grad=dict(max_norm=5.0, norm_type=2))

# the OneCycle shape; a child that re-binds lr / max_epochs rebuilds param_scheduler from it
one_cycle = dict(type='OneCycleLR', pct_start=0.05, div_factor=3.0, final_div_factor=20.0,
                 anneal_strategy='linear', begin=0, by_epoch=True, convert_to_iter_based=True)
param_scheduler = [dict(one_cycle, eta_max=lr, end=max_epochs)]

train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=1)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')

auto_scale_lr = dict(enable=False, base_batch_size=16)
