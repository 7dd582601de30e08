# TGRIP long range with a timm image model as the semantic teacher (the example plugin).
# Everything but the teacher comes from configs/tgrip_clipb16_long.py; the teacher class lives
# in projects/example_project/timm_teacher/ and registers itself in tgrip's TEACHERS when
# custom_imports imports it. Run from the repository root:
#     python tools/create_semantic_gt.py projects/example_project/configs/tgrip_timm_teacher_long.py
#     bash tools/dist_train.sh projects/example_project/configs/tgrip_timm_teacher_long.py 8
_base_ = ['../../../configs/tgrip_clipb16_long.py']

custom_imports = dict(imports=['projects.example_project.timm_teacher'],
                      allow_failed_imports=False)

# RANDOM INIT (pretrained=None) so the example runs offline; set pretrained=True (timm's weights,
# Hugging Face cache) or a local state-dict path for a teacher that carries semantics.
# _delete_: the open_clip teacher's keys (model_name tag, pretrained='openai', ...) must not leak
# into this class's arguments. Nothing else is restated: the semantic head's width and the
# semantic-GT transform's teacher / cache are late-bound from these variables by the tools
# (tgrip/utils/semantic_refs.py). Its own store folder (the slug names the teacher) sits under
# the base config's semantic_cache.root.
semantic_teacher = dict(_delete_=True, type='TimmImageTeacher', model_name='resnet18',
                        pretrained=None, init_seed=0)  # 512-d (timm's resnet18 features)
# IoU / VPQ only: an image teacher without a text tower has no class prompts for BEVSemanticMetric
test_evaluator = dict(_delete_=True, type='BEVInstanceMetric')
