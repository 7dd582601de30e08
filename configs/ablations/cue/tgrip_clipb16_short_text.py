# Table III "Text Class", short range: CLIP ViT-B/16 text embedding of each category prompt.
_base_ = ['../../tgrip_clipb16_short.py']

semantic_teacher = dict(type='OpenCLIPTextTeacher')
semantic_iou_threshold = 0.9
