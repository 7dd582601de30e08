# nuScenes temporal BEV windows, for any range: a config adds one of ../ranges/{long,short}.py
# to its _base_, whose top-level `bev_grid` fills the `bev_grid=None` of the datasets below
# (and the model's) when a tool reads the config (tgrip/utils/grid_refs.py). The transforms
# read the grid from the data items, so the pipelines serve every range. The BEV is 2-D: the
# heights the encoder samples are its own `pillar_heights`.
dataset_type = 'NuScenesBEVDataset'
data_root = 'data/nuscenes/'
input_frames = (-2, -1, 0)
output_frames = (-1, 0, 1, 2, 3, 4)
# Vehicles as the authors (the 10 nuScenes vehicle.* classes); min_visibility=1 keeps all,
# 2 is the FIERY/PowerBEV protocol.
min_visibility = 1
image_size = (448, 800)  # network input (H, W)

train_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.5),  # libjpeg decodes at 1/2 directly
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=(0.495, 0.505),
         crop_top=(0.0, 0.05), zoom=(0.95, 1.05), rotate=(-2.5, 2.5), is_train=True),
    dict(type='BEVRigidAug', max_translation=(30.0, 20.0), max_yaw=20.0),
    dict(type='GenerateBEVTargets', min_visibility=min_visibility),  # grid from the dataset
    dict(type='PackBEVInputs'),
]
test_pipeline = [
    dict(type='LoadMultiViewImages', decode_scale=0.5),  # libjpeg decodes at 1/2 directly
    dict(type='MultiViewImageAug', final_size=image_size, resize_scale=0.5, is_train=False),
    dict(type='GenerateBEVTargets', min_visibility=min_visibility),  # grid from the dataset
    dict(type='PackBEVInputs'),
]

# Workers restart every epoch and seed numpy / random from torch's per-epoch worker seed, so
# augmentation differs per epoch and --resume replays it exactly (tgrip/engine/worker_seeding.py).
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

# IoU / VPQ over t = 0..4 (tgrip.evaluation.BEVInstanceMetric, keys bev/iou, bev/vpq, ...);
# default_runtime keeps the best checkpoint by bev/vpq.
val_evaluator = dict(type='BEVInstanceMetric')
test_evaluator = val_evaluator
