# The tiny random-init open_clip model (tgrip/teachers/tiny_clip.py): RANDOM INIT, CARRIES NO
# SEMANTICS. For tests, CI and the CPU demo only: it exercises the whole teacher pipeline offline
# (crops, preprocessing, batching, cache, text prompts) in seconds; never report results with it.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='tgrip-tiny-random',
                        pretrained=None, init_seed=0)
semantic_cache = dict(root='data/demo/semantic_cache', dtype='float16')
# sem/iou_<class> threshold: a random-init teacher has no meaning; 0.5 only exercises the metric.
semantic_iou_threshold = 0.5
