# Cue ablation "Visual + Class": normalize(unit image embedding of the crop + unit text embedding
# of the category prompt) from the same CLIP ViT-B/16 (FusedTeacher), 512-d, long range (±50 m at
# 0.5 m, 200 x 200 cells).
# Paper: Table III "Visual + Class", long range.
# Run:
#     python tools/create_semantic_gt.py configs/ablations/cue/tgrip_clipb16_long_visual-class.py
#     bash tools/dist_train.sh configs/baseline_long.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/ablations/cue/tgrip_clipb16_long_visual-class.py 8
#     python tools/test.py configs/ablations/cue/tgrip_clipb16_long_visual-class.py \
#         work_dirs/tgrip_clipb16_long_visual-class/best_bev_vpq_epoch_N.pth
_base_ = ['../../tgrip_clipb16_long.py']

# The same open_clip model and weights, image and text towers fused; its own cache store.
semantic_teacher = dict(type='FusedTeacher')
