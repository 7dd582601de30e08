# The generated demo dataroot (800x450 images) at CPU sizes: 112x200 inputs, 80x80 cells of 1 m.
_base_ = ['./nus_bev.py', '../ranges/long.py']
data_root = 'data/demo/'
bev_grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0))
image_size = (112, 200)

train_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.25),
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
