# SigLIP2 ViT-B/16 at 224 px (open_clip 'ViT-B-16-SigLIP2', WebLI weights, timm/ViT-B-16-SigLIP2
# on the Hugging Face hub; the authors' google/siglip2-base-patch16-224), 768-d. Its text tower
# uses a Hugging Face tokenizer, which also needs the hub cache the first time. See clip_b16.py.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16-SigLIP2',
                        pretrained='webli')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
# sem/iou_<class> threshold: SigLIP's image-text cosines sit lower than CLIP's (its sigmoid loss has
# a learned bias); a starting value, not calibrated here.
semantic_iou_threshold = 0.1
