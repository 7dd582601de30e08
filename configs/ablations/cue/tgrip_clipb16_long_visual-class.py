# Cue ablation "Visual + Class": normalize(unit image embedding of the crop + unit text embedding
# of the category prompt) from the same CLIP ViT-B/16 (FusedTeacher), 512-d, long range (±50 m at
# 0.5 m, 200 x 200 cells).
# Paper: Table III "Visual + Class", long range.
_base_ = ['../../tgrip_clipb16_long.py']

# The same open_clip model and weights, image and text towers fused; its own cache store.
semantic_teacher = dict(type='FusedTeacher')
# the target normalize(unit image + unit prompt) has a cosine of about (1 + c) / sqrt(2 + 2c) with
# its prompt, c the image-text cosine (~0.3): ~0.8 (not calibrated here)
semantic_iou_threshold = 0.7
