# TGRIP with the CLIP ViT-L/14 image teacher (768-d, the paper's best), long range (±50 m at 0.5 m,
# 200 x 200 cells).
# Paper: Table I "Ours - TGRIP, CLIP-L/14" and Table II "CLIP-L/14", long range.
# The stage-2 recipe (_base_/stage2/tgrip_long.py) with this teacher.
# Run:
#     python tools/create_semantic_gt.py configs/tgrip_clipl14_long.py
#     bash tools/dist_train.sh configs/baseline_long.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/tgrip_clipl14_long.py 8
#     python tools/test.py configs/tgrip_clipl14_long.py \
#         work_dirs/tgrip_clipl14_long/best_bev_vpq_epoch_N.pth
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_l14.py']
