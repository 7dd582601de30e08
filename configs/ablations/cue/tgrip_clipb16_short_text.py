# Cue ablation "Text Class": every vehicle's target is the CLIP ViT-B/16 text embedding of its
# category prompt ("a photo of a car", ...; OpenCLIPTextTeacher), 512-d, short range
# (±15 m at 0.15 m, 200 x 200 cells; centre NMS kernel 13).
# Paper: Table III "Text Class", short range.
# Run:
#     python tools/create_semantic_gt.py configs/ablations/cue/tgrip_clipb16_short_text.py
#     bash tools/dist_train.sh configs/baseline_short.py 8  # stage 1 -> its stage1.pth
#     bash tools/dist_train.sh configs/ablations/cue/tgrip_clipb16_short_text.py 8
#     python tools/test.py configs/ablations/cue/tgrip_clipb16_short_text.py \
#         work_dirs/tgrip_clipb16_short_text/best_bev_vpq_epoch_N.pth
_base_ = ['../../tgrip_clipb16_short.py']

# The same open_clip model and weights as the image teacher, its text tower; the cache keeps one
# store per teacher, so this one sits beside the image teacher's.
semantic_teacher = dict(type='OpenCLIPTextTeacher')
