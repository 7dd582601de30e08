# Overrides that turn configs/_base_/models/tgrip.py into the authors' forward, so their released
# checkpoints (converted by tools/model_converters/tgrip_official_to_mmengine.py) load and compute
# what their code computes. Each entry reproduces one behaviour the default model changes on
# purpose (docs/official_model.md lists them with the facts behind them). Used as
# `model = _base_.official_model` by configs/_base_/official/*.py; the name is not `model` so
# this file can sit beside a stage-2 base.
official_model = dict(
    bev_encoder=dict(
        # their 6 layers all read the learned query, so only the last reached the output: the
        # converter maps that layer onto this single one (bug C)
        num_layers=1,
        query_as_pos=True,  # the learned query doubles as positional embedding
        pillar_xy='cell_centre',  # their query positions (x = 49.75 - 0.5 r, long range)
        projection='official',  # diagonal-only intrinsics rescale (bug A), u / W_f, z > 0
        aug_order='after_ego',  # A inv(E_t) (bug B; the same at test time, A = I)
        layer_cfg=dict(
            # per-frame SA without a previous frame, reference points (row, column) (bug D)
            self_attn_cfg=dict(type='BEVDeformableSelfAttention', ref_order='row_col'),
            # all 8 pillar points keep their softmax weight, valid or not
            cross_attn_cfg=dict(mask_invalid_points=False))),
    # their spconv SparseUNet stage between view transform and temporal module, as dense convs
    bev_neck=dict(type='BEVResUNet', in_channels=128, mid_channels=64),
    temporal=dict(motion_transpose_logits=True,  # the `.mT` of the motion module
                  pos_embed_float32_angles=True),  # their float32 sinusoid table
    # four pyramids: + the auxiliary offsets head; PowerBEV's padded 2x2 max-pool shortcut and
    # bilinear (align_corners) decoder resize
    head=dict(tasks=dict(segmentation=2, flow=2, centerness=1, offsets=2),
              pyramid=dict(skip_resize='bilinear', down_shortcut='pad_maxpool2')),
    semantic_head=dict(outer_residual=True),  # x <- block(x) + x around each residual block
)
