# A tiny TGRIP for CPU tests and the demo (same architecture, small widths): EfficientViT-b0,
# C = 32, 2 encoder layers, a small temporal transformer and one shared small pyramid.
# Images of any size work (the demo's are 112x200); the grid comes from the dataset
# (nus_bev_demo.py: 80x80 cells of 1 m), with the range's centre-NMS window:
# model = dict(bev_grid=_base_.bev_grid, postprocess=dict(nms_kernel=_base_.nms_kernel)).
# Sides of the grid must be divisible by temporal.patch_size (4).

semantic_head = dict(type='SemanticHead', in_channels=32, num_frames=3, hidden_channels=32,
                     num_blocks=1, dropout=0.1, outer_residual=False,
                     loss_semantic=dict(type='SemanticCosineLoss'))

model = dict(
    type='TGRIP',
    # bev_grid: not set here (the dataset's grid, passed by the top-level config; a None
    # here would make mmengine refuse to merge the child's dict into it)
    data_preprocessor=dict(type='BEVDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375]),
    backbone=dict(type='TimmBackbone', model_name='efficientvit_b0', out_indices=(1, 2),
                  pretrained=None),
    neck=dict(type='AGPNeck', in_channels=(32, 64), out_channels=32, scales=(1, 2)),
    bev_encoder=dict(type='BEVFormerEncoder', embed_dims=32, num_layers=2, num_heads=4,
                     num_points_self=4, num_points_cross=1,
                     pillar_heights=(-1.0, 0.5, 2.0, 3.5), ffn_dims=64, dropout=0.1),
    temporal=dict(type='PredFormerTemporal', in_channels=32, num_frames=3, ego_channels=6,
                  embed_dim=32, depth=1, num_heads=2, patch_size=4, mlp_ratio=2.0,
                  drop_rate=0.1, attn_drop_rate=0.1, drop_path_rate=0.1,
                  use_motion_module=True),
    head=dict(type='MultiTaskPyramidHead', tasks=dict(segmentation=2, flow=2, centerness=1),
              pyramid=dict(type='PyramidPredictor', in_channels=32, out_channels=16,
                           in_frames=3, out_frames=6, mid_channels=(8, 8, 12, 12, 16)),
              shared_pyramid=True,
              losses=dict(
                  segmentation=dict(type='SegmentationLoss', class_weights=(1.0, 2.0),
                                    top_k_ratio=0.25, future_discount=0.95, ignore_index=255),
                  flow=dict(type='FlowLoss', beta=1.0, ignore_index=255),
                  centerness=dict(type='CenternessLoss'),
                  offsets=dict(type='OffsetLoss', ignore_index=255))),
    # semantic_head: absent = None, the baseline (see the top of this file)
    loss_weighting=dict(type='UncertaintyWeighting'),
    postprocess=dict(conf_threshold=0.1),  # + the range's nms_kernel (see the top)
)
