# TGRIP with the CLIP ViT-B/16 image teacher (512-d), long range (±50 m at 0.5 m, 200 x 200 cells).
# Paper: Table I "Ours - TGRIP, CLIP-B/16", Table II "CLIP-B/16" and Table III "Visual" (the
# caption of Table III names CLIP-B/16), long range.
# The stage-2 recipe (_base_/stage2/tgrip_long.py: semantic head + cosine loss, lr 3e-5, 40 epochs,
# from the baseline's stage1.pth) with this teacher; head width, targets and cache follow it.
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_b16.py']
