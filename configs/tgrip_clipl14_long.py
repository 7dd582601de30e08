# TGRIP with the CLIP ViT-L/14 image teacher (768-d, the paper's best), long range (±50 m at 0.5 m,
# 200 x 200 cells).
# Paper: Table I "Ours - TGRIP, CLIP-L/14" and Table II "CLIP-L/14", long range.
# The stage-2 recipe (_base_/stage2/tgrip_long.py) with this teacher.
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_l14.py']
