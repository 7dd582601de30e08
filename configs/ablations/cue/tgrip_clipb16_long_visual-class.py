# Table III "Visual + Class", long range: CLIP ViT-B/16 image + prompt embeddings fused.
_base_ = ['../../tgrip_clipb16_long.py']

semantic_teacher = dict(type='FusedTeacher')
semantic_iou_threshold = 0.7
