# Teacher ablation: the CLIP ViT-B/32 image teacher (512-d), short range (±15 m at 0.15 m, 200 x
# 200 cells; centre NMS kernel 13).
# Paper: Table II "CLIP-B/32", short range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
# Run:
#     python tools/create_semantic_gt.py configs/ablations/teacher/tgrip_clipb32_short.py
#     bash tools/dist_train.sh configs/baseline_short.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/ablations/teacher/tgrip_clipb32_short.py 8
#     python tools/test.py configs/ablations/teacher/tgrip_clipb32_short.py \
#         work_dirs/tgrip_clipb32_short/best_bev_vpq_epoch_N.pth
_base_ = ['../../_base_/stage2/tgrip_short.py',
          '../../_base_/teachers/clip_b32.py']
