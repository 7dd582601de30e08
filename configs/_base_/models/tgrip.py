# TGRIP at the paper's sizes; without `semantic_head` it is the baseline. `bev_grid` and
# `nms_kernel` come from a range file and the head width from the teacher, filled in by every
# tool (late binding: docs/train_test.md).
_dim_ = 128  # BEV embedding width C
_num_frames_ = 3  # input frames T_in (the dataset's input_frames)

# the semantic head (stage 2 adds it as `model.semantic_head`); out_channels is late-bound
semantic_head = dict(type='SemanticHead', in_channels=_dim_, num_frames=_num_frames_,
                     hidden_channels=1024, num_blocks=2, dropout=0.1, outer_residual=False,
                     loss_semantic=dict(type='SemanticCosineLoss'))

model = dict(
    type='TGRIP',
    bev_grid=None,
    data_preprocessor=dict(type='BEVDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375]),
    # EfficientViT-L2, strides 8 and 16 only; pretrained: a local timm checkpoint or None
    backbone=dict(type='TimmBackbone', model_name='efficientvit_l2', out_indices=(1, 2),
                  pretrained=None),
    neck=dict(type='AGPNeck', in_channels=(128, 256), out_channels=_dim_, scales=(1, 2)),
    bev_encoder=dict(type='BEVFormerEncoder', embed_dims=_dim_, num_layers=6, num_heads=4,
                     num_points_self=8, num_points_cross=1, ffn_dims=1024, dropout=0.1),
    temporal=dict(type='PredFormerTemporal', in_channels=_dim_, num_frames=_num_frames_,
                  ego_channels=6, embed_dim=256, depth=2, num_heads=8, patch_size=4,
                  mlp_ratio=4.0, drop_rate=0.1, attn_drop_rate=0.1, drop_path_rate=0.1,
                  use_motion_module=True),
    # one pyramid per task; add offsets=2 to `tasks` for the authors' fourth head
    head=dict(type='MultiTaskPyramidHead', tasks=dict(segmentation=2, flow=2, centerness=1),
              pyramid=dict(type='PyramidPredictor', in_channels=_dim_, out_channels=64,
                           in_frames=_num_frames_, out_frames=6,
                           mid_channels=(16, 24, 32, 48, 64)),
              shared_pyramid=False,
              losses=dict(
                  segmentation=dict(type='SegmentationLoss', class_weights=(1.0, 2.0),
                                    top_k_ratio=0.25, future_discount=0.95, ignore_index=255),
                  flow=dict(type='FlowLoss', beta=1.0, ignore_index=255),
                  centerness=dict(type='CenternessLoss'),
                  offsets=dict(type='OffsetLoss', ignore_index=255))),
    loss_weighting=dict(type='UncertaintyWeighting'),
    postprocess=dict(conf_threshold=0.1, nms_kernel=None),
    # predict leaves the training-only semantic head out (stage-2 configs: 'auto'); the CPU
    # inference rewrites are a step on the loaded model, --optimize (docs/inference.md)
    test_cfg=dict(semantic=False),
)
