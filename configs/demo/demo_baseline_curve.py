# The demo's stage 1 trained three times longer and validated after every epoch: its learning
# curve on the validation scene (docs/benchmarks.md, "What limits the demo"); not part of
# `make demo`. Every point but the last is mid-schedule (one cycle over all 6 epochs).
_base_ = ['./demo_baseline.py']

max_epochs = 6  # 480 iterations
param_scheduler = [dict(_base_.one_cycle, eta_max=_base_.lr, end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
