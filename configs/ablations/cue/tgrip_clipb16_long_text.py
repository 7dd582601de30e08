# Cue ablation "Text Class": every vehicle's target is the CLIP ViT-B/16 text embedding of its
# category prompt ("a photo of a car", ...; OpenCLIPTextTeacher), 512-d, long range
# (±50 m at 0.5 m, 200 x 200 cells).
# Paper: Table III "Text Class", long range.
_base_ = ['../../tgrip_clipb16_long.py']

# The same open_clip model and weights as the image teacher, its text tower; the cache keeps one
# store per teacher, so this one sits beside the image teacher's.
semantic_teacher = dict(type='OpenCLIPTextTeacher')
