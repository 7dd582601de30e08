# The generated demo dataroot (tools/make_demo_data.py, 800x450 images) at CPU-friendly sizes:
# 112x200 network images (decoded at 1/4 by libjpeg, then augmented) and an 80x80 BEV grid of
# 1 m cells over ±40 m (the demo's own range; the centre-NMS window is the long range's).
_base_ = ['./nus_bev.py', '../ranges/long.py']
data_root = 'data/demo/'
bev_grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0))
image_size = (112, 200)

train_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.25),
    # scales are relative to the 800x450 files: 0.25 -> 200x112.5
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=(0.2475, 0.2525),
         crop_top=(0.0, 0.05), zoom=(0.95, 1.05), rotate=(-2.5, 2.5), is_train=True),
    dict(type='BEVRigidAug', max_translation=(30.0, 20.0), max_yaw=20.0),
    dict(type='GenerateBEVTargets', min_visibility=1),
    dict(type='PackBEVInputs'),
]
test_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.25),
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=0.25, is_train=False),
    dict(type='GenerateBEVTargets', min_visibility=1),
    dict(type='PackBEVInputs'),
]
train_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, pipeline=train_pipeline))
val_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, pipeline=test_pipeline))
test_dataloader = val_dataloader
