# A tiny TGRIP for CPU tests and the demo: the architecture of ./tgrip.py with small widths and
# depths (EfficientViT-b0, C = 32, 2 encoder layers on 4 pillar heights, a small temporal
# transformer, one shared small pyramid). Images of any size work (the demo's are 112x200); the
# grid and the centre-NMS window are late-bound from the range as in ./tgrip.py (the demo's:
# nus_bev_demo.py, 80x80 cells of 1 m).
# Sides of the grid must be divisible by temporal.patch_size (4).
_base_ = ['./tgrip.py']

semantic_head = dict(in_channels=32, hidden_channels=32, num_blocks=1)

model = dict(
    backbone=dict(model_name='efficientvit_b0'),
    neck=dict(in_channels=(32, 64), out_channels=32),
    bev_encoder=dict(embed_dims=32, num_layers=2, num_points_self=4,
                     pillar_heights=(-1.0, 0.5, 2.0, 3.5), ffn_dims=64),
    temporal=dict(in_channels=32, embed_dim=32, depth=1, num_heads=2, mlp_ratio=2.0),
    head=dict(pyramid=dict(in_channels=32, out_channels=16, mid_channels=(8, 8, 12, 12, 16)),
              shared_pyramid=True),
)
