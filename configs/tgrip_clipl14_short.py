# TGRIP with the CLIP ViT-L/14 image teacher (768-d, the paper's best), short range
# (±15 m at 0.15 m, 200 x 200 cells; centre NMS kernel 13).
# Paper: Table I "Ours - TGRIP, CLIP-L/14" and Table II "CLIP-L/14", short range.
# The stage-2 recipe (_base_/stage2/tgrip_short.py) with this teacher.
_base_ = ['./_base_/stage2/tgrip_short.py', './_base_/teachers/clip_l14.py']
