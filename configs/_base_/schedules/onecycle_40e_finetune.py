# Stage 2 of the paper: the stage-1 recipe at max lr 3e-5 for 40 epochs.
_base_ = ['./onecycle_70e.py']
max_epochs = 40
lr = 3e-5
optim_wrapper = dict(optimizer=dict(lr=lr))
param_scheduler = [dict(_base_.one_cycle, eta_max=lr, end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs)
