# CLIP ViT-B/16 (OpenAI weights) image teacher, 512-d. `pretrained='openai'` is fetched by open_clip
# into the Hugging Face cache where there is a network; offline, download the checkpoint once and
# set pretrained='/path/to/open_clip_model.bin' (preprocess_tag='openai').
# tools/create_semantic_gt.py and the semantic-GT transform read these two variables; the semantic
# head takes its width from the teacher's describe() (open_clip's model table: 512 here).
semantic_teacher = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16', pretrained='openai')
semantic_cache = dict(root='data/nuscenes/semantic_cache', dtype='float16')
# sem/iou_<class> (BEVSemanticMetric): a cell shows a prompt above this cosine. The targets are
# image embeddings and the prompts text embeddings; CLIP puts a matching image-text pair at a cosine
# of about 0.25-0.35 and unrelated pairs lower. A starting value, not calibrated on nuScenes here
# (no CLIP weights offline); sem/cos and sem/top1 need no threshold.
semantic_iou_threshold = 0.25
