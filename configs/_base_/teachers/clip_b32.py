# CLIP ViT-B/32 image teacher, 512-d (weights as clip_b16.py).
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-32', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
semantic_iou_threshold = 0.25
