# The 12-epoch learning curve (960 iterations) on images of 224x400 instead of 112x200:
# half the metres of ground per image row (docs/benchmarks.md, "Where the demo loses its
# vehicles"); not part of `make demo`.
_base_ = ['./demo_baseline_curve.py']

image_size = (224, 400)
train_pipeline = [
    dict(t, decode_scale=0.5) if t['type'] == 'LoadMultiViewImages' else
    dict(t, final_size=image_size, resize_scale=(0.495, 0.505))
    if t['type'] == 'MultiViewImageAug' else t for t in _base_.train_pipeline]
test_pipeline = [
    dict(t, decode_scale=0.5) if t['type'] == 'LoadMultiViewImages' else
    dict(t, final_size=image_size, resize_scale=0.5)
    if t['type'] == 'MultiViewImageAug' else t for t in _base_.test_pipeline]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))

max_epochs = 12
param_scheduler = [dict(_base_.one_cycle, eta_max=_base_.lr, end=max_epochs)]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
