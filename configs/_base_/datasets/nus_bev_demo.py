# The generated demo dataroot (800x450 images) at CPU sizes: 112x200 inputs, 80x80 cells of 1 m.
_base_ = ['./nus_bev.py', '../ranges/long.py']
data_root = 'data/demo/'
bev_grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0))
# centre-NMS window of 3 cells of 1 m, not the long range's 5 of 0.5 m: chosen on the
# validation scene (docs/benchmarks.md, "What limits the demo")
nms_kernel = 3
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
# two held-out scenes of the val infos: validation (every choice: settings, the checkpoint to
# keep) and test (the reported table only)
val_scenes = ['scene-0916']
test_scenes = ['scene-0103']
val_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, pipeline=test_pipeline, scenes=val_scenes))
test_dataloader = dict(
    batch_size=1, num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, pipeline=test_pipeline, scenes=test_scenes))
