# The demo's stage 1 given more data and time (docs/benchmarks.md, "What limits the demo"), not
# part of `make demo`: scenes of 40 keyframes instead of 16 (272 training windows instead of
# 80; `tools/make_demo_data.py --out data/demo_long --scenes 10 --samples 40`), 9 epochs
# (2448 iterations, 15 times the demo's), validated after every epoch.
_base_ = ['./demo_baseline_curve.py']

data_root = 'data/demo_long/'
train_dataloader = dict(dataset=dict(data_root=data_root))
val_dataloader = dict(dataset=dict(data_root=data_root))
test_dataloader = dict(dataset=dict(data_root=data_root))

max_epochs = 9
param_scheduler = [dict(_base_.one_cycle, eta_max=_base_.lr, end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
