# Cue ablation "Text Class": every vehicle's target is the CLIP ViT-B/16 text embedding of its
# category prompt ("a photo of a car", ...; OpenCLIPTextTeacher), 512-d, short range
# (±15 m at 0.15 m, 200 x 200 cells; centre NMS kernel 13).
# Paper: Table III "Text Class", short range.
_base_ = ['../../tgrip_clipb16_short.py']

# The same open_clip model and weights as the image teacher, its text tower; the cache keeps one
# store per teacher, so this one sits beside the image teacher's.
semantic_teacher = dict(type='OpenCLIPTextTeacher')
# the targets are the CLIP text embeddings of the prompts, which sit at cosines of about 0.7-0.9
# with each other: the IoU threshold is higher than the image teachers' (not calibrated here)
semantic_iou_threshold = 0.9
