# CLIP ViT-B/16 (OpenAI weights) image teacher, 512-d. `pretrained='openai'` is fetched by open_clip
# into the Hugging Face cache where there is a network; offline, download the checkpoint once and
# set pretrained='/path/to/open_clip_model.bin' (preprocess_tag='openai').
# tools/create_semantic_gt.py and the semantic-GT transform read these two variables; the semantic
# head takes its width from the teacher's describe() (open_clip's model table: 512 here).
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
