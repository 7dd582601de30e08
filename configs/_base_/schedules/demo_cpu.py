# The demo's schedule and logging, shared by both demo stages: the paper's schedule shape
# (./onecycle_70e.py: AdamW, OneCycle from max/3 with 5 % warm-up and linear decay to max/60,
# clip 5) at a CPU scale: a log line every 18 iterations (twice per epoch of the demo's 36
# training windows at batch 1) and one kept checkpoint. Each stage sets its length, peak lr and
# intervals:
#     max_epochs, lr = N, LR
#     optim_wrapper = dict(optimizer=dict(lr=lr))
#     param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
#     train_cfg = dict(max_epochs=max_epochs, val_interval=K)
#     default_hooks = dict(checkpoint=dict(interval=K))
_base_ = ['./onecycle_70e.py', '../default_runtime.py']

default_hooks = dict(logger=dict(interval=18), checkpoint=dict(max_keep_ckpts=1))
log_processor = dict(window_size=18)
vis_backends = [dict(type='LocalVisBackend')]
visualizer = dict(vis_backends=vis_backends)
