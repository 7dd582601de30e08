# A tiny TGRIP for CPU tests and the demo: ./tgrip.py with small widths and depths. The grid
# sides must be divisible by temporal.patch_size (4).
_base_ = ['./tgrip.py']
_dim_ = 32

semantic_head = dict(in_channels=_dim_, hidden_channels=32, num_blocks=1)

model = dict(
    backbone=dict(model_name='efficientvit_b0'),
    neck=dict(in_channels=(32, 64), out_channels=_dim_),
    bev_encoder=dict(embed_dims=_dim_, num_layers=2, num_points_self=4,
                     pillar_heights=(-1.0, 0.5, 2.0, 3.5), ffn_dims=64,
                     # exported graphs: the demo rig's cameras overlap more than nuScenes'
                     # (1.8 visible camera-query pairs per query, nuScenes 1.15)
                     layer_cfg=dict(cross_attn_cfg=dict(packed_pairs=2.0))),
    temporal=dict(in_channels=_dim_, embed_dim=32, depth=1, num_heads=2, mlp_ratio=2.0),
    head=dict(pyramid=dict(in_channels=_dim_, out_channels=16, mid_channels=(8, 8, 12, 12, 16)),
              shared_pyramid=True),
)
