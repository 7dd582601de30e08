# Table III "Visual + Class", short range: CLIP ViT-B/16 image + prompt embeddings fused.
_base_ = ['../../tgrip_clipb16_short.py']

semantic_teacher = dict(type='FusedTeacher')
semantic_iou_threshold = 0.7
