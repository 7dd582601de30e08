# TGRIP at the paper's hyperparameters (the authors' model). Baseline: no semantic head.
#
# Nothing here knows the range: `bev_grid=None` and `nms_kernel=None` below are filled from the
# top-level `bev_grid` / `nms_kernel` of a range file (../ranges/) by every tool (late binding,
# tgrip/utils/grid_refs.py). A top-level config lists the pieces:
#     _base_ = ['./_base_/datasets/nus_bev.py', './_base_/ranges/long.py',
#               './_base_/models/tgrip.py', ...]
#
# Stage 2 (TGRIP proper) adds the semantic head (configs/_base_/stage2/): its out_channels (the
# teacher's width) is left unset and filled from the top-level `semantic_teacher`'s describe()
# by every tool (late binding, tgrip/utils/semantic_refs.py), so the width is never typed.

# Recipe of the semantic head (the authors') and its loss, without out_channels (see above).
semantic_head = dict(type='SemanticHead', in_channels=128, num_frames=3, hidden_channels=1024,
                     num_blocks=2, dropout=0.1, outer_residual=False,
                     loss_semantic=dict(type='SemanticCosineLoss'))

model = dict(
    type='TGRIP',
    bev_grid=None,  # late-bound: the range's top-level bev_grid (see the top)
    data_preprocessor=dict(type='BEVDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375]),
    # EfficientViT-L2, strides 8 and 16 only (the stride-32 stage, 41.4 M, is never built).
    # pretrained: a local timm checkpoint of efficientvit_l2.r256_in1k (never downloaded).
    backbone=dict(type='TimmBackbone', model_name='efficientvit_l2', out_indices=(1, 2),
                  pretrained=None),
    neck=dict(type='AGPNeck', in_channels=(128, 256), out_channels=128, scales=(1, 2)),
    # 6 chained layers, 4 heads, 8 TSA points, 1 SCA point per each of the 8 pillar heights
    # (linspace(-3.375, 5.375, 8), the encoder's default), FFN 1024, dropout 0.1.
    bev_encoder=dict(type='BEVFormerEncoder', embed_dims=128, num_layers=6, num_heads=4,
                     num_points_self=8, num_points_cross=1, ffn_dims=1024, dropout=0.1),
    # BEVPredFormer: patch 4, dim 256, 2 TripletTST blocks, 8 heads, 6 ego-motion channels;
    # bev_size comes from the grid.
    temporal=dict(type='PredFormerTemporal', in_channels=128, num_frames=3, ego_channels=6,
                  embed_dim=256, depth=2, num_heads=8, patch_size=4, mlp_ratio=4.0,
                  drop_rate=0.1, attn_drop_rate=0.1, drop_path_rate=0.1,
                  use_motion_module=True),
    # One pyramid per task (authors), T_in 3 -> T_out 6, channels 16/24/32/48/64. Add
    # offsets=2 to `tasks` for the authors' fourth (auxiliary) head: only the losses of the
    # head's tasks are built, so the offsets loss waits here.
    head=dict(type='MultiTaskPyramidHead', tasks=dict(segmentation=2, flow=2, centerness=1),
              pyramid=dict(type='PyramidPredictor', in_channels=128, out_channels=64,
                           in_frames=3, out_frames=6, mid_channels=(16, 24, 32, 48, 64)),
              shared_pyramid=False,
              losses=dict(
                  segmentation=dict(type='SegmentationLoss', class_weights=(1.0, 2.0),
                                    top_k_ratio=0.25, future_discount=0.95, ignore_index=255),
                  flow=dict(type='FlowLoss', beta=1.0, ignore_index=255),
                  centerness=dict(type='CenternessLoss'),
                  offsets=dict(type='OffsetLoss', ignore_index=255))),
    # semantic_head: absent = None, the baseline (see the top of this file)
    loss_weighting=dict(type='UncertaintyWeighting'),
    postprocess=dict(conf_threshold=0.1, nms_kernel=None),  # nms_kernel: the range's
    # CPU inference rewrites (off: results bit-identical to the plain layers; on: within float
    # rounding, tested; training is unchanged by all three):
    #   winograd=True: the plain 3x3 convolutions of float32 inference run NNPACK's Winograd
    #     kernels (WinogradConv2d; 0.83x the paper forward's time on an AVX2 CPU);
    #   fold_bn=True: batch norms folded into the convolution before them (BNFoldedConv2d);
    #   fast_gelu=True: the backbone's tanh GELU as x * sigmoid(2u) (FastGELUTanh).
    # From the command line, e.g. --cfg-options model.test_cfg.winograd=True
    # model.test_cfg.fold_bn=True model.test_cfg.fast_gelu=True
    test_cfg=dict(winograd=False, fold_bn=False, fast_gelu=False),
)
