# CLIP ViT-L/14 image teacher, 768-d (weights as clip_b16.py).
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-L-14', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
semantic_iou_threshold = 0.25
