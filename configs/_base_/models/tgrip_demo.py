# The demo's model (configs/demo/*): tgrip_tiny.py with ONE attention head in the BEV encoder, so
# that each head is 32 channels wide as in the paper's encoder (128 channels / 4 heads) instead
# of tgrip_tiny's 8 (32 / 4). The deformable attention gathers and scatters one row per head,
# sample point and query, so 1 head of 32 is also a quarter of the rows of 4 heads of 8.
# Measured on `make demo`'s data (AMD EPYC, 2 cores, idle, 2026-12-21; README "Semantic
# metrics"): training step 1.3 s instead of 1.75 s. The accuracy moves within the seed spread:
# stage-2 held-out top-1 63.9 / 55.9 % (seeds 0 / 1) against 58.1 / 58.4 % with 4 heads,
# bev/iou 39.6 / 40.8 against 44.3 / 40.2, bev/vpq 5.2 / 11.1 against 6.0 / 6.8.
_base_ = ['./tgrip_tiny.py']

# No dropout in the demo (the paper's model has 0.1 in the encoder, the temporal module and the
# semantic head): a regulariser for 70 epochs of nuScenes, not for the demo's 108 + 144
# iterations. Drawing its masks cost 12 % of a demo_tgrip training step (0.61 vs 0.69 s, 2
# threads, median of 8 steps, two alternated rounds; AMD EPYC, 2 cores, 2026-12-22, scratch).
# `make demo` without it (and with session 12's other changes: README, "Demo sizing"): stage 1
# IoU 38.54 / VPQ 7.78, stage 2 top-1 63.37 %; with it, before: 31.93 / 6.61 and 63.00 %.
semantic_head = dict(dropout=0.0)
model = dict(bev_encoder=dict(num_heads=1, dropout=0.0),
             temporal=dict(drop_rate=0.0, attn_drop_rate=0.0, drop_path_rate=0.0))
