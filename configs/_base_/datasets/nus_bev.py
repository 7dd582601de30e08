# nuScenes windows for any range: `bev_grid=None` is filled from a range file (../ranges/).
dataset_type = 'NuScenesBEVDataset'
data_root = 'data/nuscenes/'
input_frames = (-2, -1, 0)
output_frames = (-1, 0, 1, 2, 3, 4)
min_visibility = 1  # 1 keeps every vehicle (the authors'); 2 is FIERY / PowerBEV's
image_size = (448, 800)  # network input (H, W)

train_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.5),
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=(0.495, 0.505),
         crop_top=(0.0, 0.05), zoom=(0.95, 1.05), rotate=(-2.5, 2.5), is_train=True),
    dict(type='BEVRigidAug', max_translation=(30.0, 20.0), max_yaw=20.0),
    dict(type='GenerateBEVTargets', min_visibility=min_visibility),
    dict(type='PackBEVInputs'),
]
test_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.5),
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=0.5, is_train=False),
    dict(type='GenerateBEVTargets', min_visibility=min_visibility),
    dict(type='PackBEVInputs'),
]

# per-epoch worker seeds that --resume replays (tgrip/engine/worker_seeding.py)
train_dataloader = dict(
    batch_size=2,
    num_workers=2,
    persistent_workers=False,
    worker_init_fn=dict(type='tgrip.seed_worker_from_torch'),
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(type=dataset_type, data_root=data_root, ann_file='tgrip_infos_train.pkl',
                 bev_grid=None, input_frames=input_frames, output_frames=output_frames,
                 pipeline=train_pipeline, test_mode=False))
val_dataloader = dict(
    batch_size=2,
    num_workers=2,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(type=dataset_type, data_root=data_root, ann_file='tgrip_infos_val.pkl',
                 bev_grid=None, input_frames=input_frames, output_frames=output_frames,
                 pipeline=test_pipeline, test_mode=True))
test_dataloader = val_dataloader

val_evaluator = dict(type='BEVInstanceMetric')
test_evaluator = val_evaluator
