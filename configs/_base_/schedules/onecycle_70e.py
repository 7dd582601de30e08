# Stage 1 (baseline) recipe of the paper: AdamW (wd 1e-7), OneCycle with max lr 3e-4 starting at
# max/3, 5 % warm-up and linear decay to max/60, 70 epochs, effective batch 16 (8 GPUs x 2, or
# fewer GPUs with optim_wrapper.accumulative_counts), gradient-norm clip 5.
max_epochs = 70
lr = 3e-4

# FiniteOptimWrapper stops the run at a NaN / inf loss or gradient (non_finite='skip' skips such
# steps); FrozenAwareOptimWrapperConstructor logs frozen parameters in one line.
optim_wrapper = dict(
    type='FiniteOptimWrapper', constructor='FrozenAwareOptimWrapperConstructor',
    optimizer=dict(type='AdamW', lr=lr, weight_decay=1e-7),
    clip_grad=dict(max_norm=5.0, norm_type=2))

# The OneCycle shape without its peak and length: a config that re-binds `lr` / `max_epochs`
# (which do not propagate into dicts built here) writes
#     param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
one_cycle = dict(type='OneCycleLR', pct_start=0.05, div_factor=3.0, final_div_factor=20.0,
                 anneal_strategy='linear', begin=0, by_epoch=True, convert_to_iter_based=True)
param_scheduler = [dict(one_cycle, eta_max=lr, end=max_epochs)]

train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=1)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')

# The learning rate above is for a total batch of 16; `--auto-scale-lr` style scaling uses it.
auto_scale_lr = dict(enable=False, base_batch_size=16)
