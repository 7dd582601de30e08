# A random-init open_clip model for tests: exercises the teacher path offline, means nothing.
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='tgrip-tiny-random',
                        pretrained=None, init_seed=0)
semantic_cache = dict(root='data/demo/semantic_cache', dtype='float16')
semantic_iou_threshold = 0.5
