# The demo's model (configs/demo/*): tgrip_tiny.py with ONE attention head in the BEV encoder, so
# that each head is 32 channels wide as in the paper's encoder (128 channels / 4 heads) instead
# of tgrip_tiny's 8 (32 / 4). The deformable attention gathers and scatters one row per head,
# sample point and query, so 1 head of 32 is also a quarter of the rows of 4 heads of 8.
# Measured on `make demo`'s data (AMD EPYC, 2 cores, idle, 2026-12-21; README "Semantic
# metrics"): training step 1.3 s instead of 1.75 s. The accuracy moves within the seed spread:
# stage-2 held-out top-1 63.9 / 55.9 % (seeds 0 / 1) against 58.1 / 58.4 % with 4 heads,
# bev/iou 39.6 / 40.8 against 44.3 / 40.2, bev/vpq 5.2 / 11.1 against 6.0 / 6.8.
_base_ = ['./tgrip_tiny.py']

model = dict(bev_encoder=dict(num_heads=1))
