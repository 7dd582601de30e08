# TGRIP with the CLIP ViT-L/14 image teacher (768-d, the paper's best), short range
# (±15 m at 0.15 m, 200 x 200 cells; centre NMS kernel 13).
# Paper: Table I "Ours - TGRIP, CLIP-L/14" and Table II "CLIP-L/14", short range.
# The stage-2 recipe (_base_/stage2/tgrip_short.py) with this teacher.
# Run:
#     python tools/create_semantic_gt.py configs/tgrip_clipl14_short.py
#     bash tools/dist_train.sh configs/baseline_short.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/tgrip_clipl14_short.py 8
#     python tools/test.py configs/tgrip_clipl14_short.py \
#         work_dirs/tgrip_clipl14_short/best_bev_vpq_epoch_N.pth
_base_ = ['./_base_/stage2/tgrip_short.py', './_base_/teachers/clip_l14.py']
