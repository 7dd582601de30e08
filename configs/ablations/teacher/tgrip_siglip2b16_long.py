# Teacher ablation: the SigLIP2 ViT-B/16 image teacher (768-d), long range (±50 m at 0.5 m, 200 x
# 200 cells).
# Paper: Table II "SigLIP2-B/16", long range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
# Run:
#     python tools/create_semantic_gt.py configs/ablations/teacher/tgrip_siglip2b16_long.py
#     bash tools/dist_train.sh configs/baseline_long.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/ablations/teacher/tgrip_siglip2b16_long.py 8
#     python tools/test.py configs/ablations/teacher/tgrip_siglip2b16_long.py \
#         work_dirs/tgrip_siglip2b16_long/best_bev_vpq_epoch_N.pth
_base_ = ['../../_base_/stage2/tgrip_long.py',
          '../../_base_/teachers/siglip2_b16.py']
