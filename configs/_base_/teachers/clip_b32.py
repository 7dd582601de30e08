# CLIP ViT-B/32 (OpenAI weights) image teacher, 512-d (the authors' current script). See
# clip_b16.py for the weights and the two variables.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-32', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
# sem/iou_<class> threshold: as clip_b16.py (CLIP image-text cosines; not calibrated here).
semantic_iou_threshold = 0.25
