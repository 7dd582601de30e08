# CLIP ViT-B/16 image teacher, 512-d; offline: pretrained='/path/to/open_clip_model.bin'.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
semantic_iou_threshold = 0.25  # sem/iou_<class>: a starting value, not calibrated on nuScenes
