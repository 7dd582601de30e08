# Table III "Text Class", long range: CLIP ViT-B/16 text embedding of each category prompt.
_base_ = ['../../tgrip_clipb16_long.py']

semantic_teacher = dict(type='OpenCLIPTextTeacher')
semantic_iou_threshold = 0.9
