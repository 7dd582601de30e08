# SigLIP2 ViT-B/16 image teacher (WebLI weights), 768-d.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16-SigLIP2',
                        pretrained='webli')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
semantic_iou_threshold = 0.1
