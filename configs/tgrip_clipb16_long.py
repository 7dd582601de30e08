# TGRIP with the CLIP ViT-B/16 image teacher (512-d), long range (±50 m at 0.5 m, 200 x 200 cells).
# Paper: Table I "Ours - TGRIP, CLIP-B/16", Table II "CLIP-B/16" and Table III "Visual" (the
# caption of Table III names CLIP-B/16), long range.
# The stage-2 recipe (_base_/stage2/tgrip_long.py: semantic head + cosine loss, lr 3e-5, 40 epochs,
# from the baseline's stage1.pth) with this teacher; head width, targets and cache follow it.
# Run:
#     python tools/create_semantic_gt.py configs/tgrip_clipb16_long.py
#     bash tools/dist_train.sh configs/baseline_long.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/tgrip_clipb16_long.py 8
#     python tools/test.py configs/tgrip_clipb16_long.py \
#         work_dirs/tgrip_clipb16_long/best_bev_vpq_epoch_N.pth
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_b16.py']
