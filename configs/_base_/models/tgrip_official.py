# Overrides that rebuild the authors' forward for their released checkpoints; one line each in
# docs/official_checkpoints.md. configs/_base_/official/tgrip_official.py uses it as `model`.
official_model = dict(
    bev_encoder=dict(
        num_layers=1,  # only their last layer reaches the output; the converter maps it here
        query_as_pos=True,
        pillar_xy='cell_centre',
        projection='official',
        aug_order='after_ego',
        layer_cfg=dict(
            self_attn_cfg=dict(type='BEVDeformableSelfAttention', ref_order='row_col'),
            cross_attn_cfg=dict(mask_invalid_points=False))),
    bev_neck=dict(type='BEVResUNet', mid_channels=64),  # in_channels: the official base's _dim_
    temporal=dict(motion_transpose_logits=True, pos_embed_float32_angles=True),
    head=dict(tasks=dict(segmentation=2, flow=2, centerness=1, offsets=2),
              pyramid=dict(skip_resize='bilinear', down_shortcut='pad_maxpool2')),
    semantic_head=dict(outer_residual=True),
)
