# The authors' TGRIP for their released checkpoints, WITHOUT a range: the stage-2 recipe with
# the model overrides of ../models/tgrip_official.py and their image preprocessing. A child adds
# the range (../ranges/) and the teacher (its width is the semantic head's: 512 for CLIP-B/16,
# 768 for CLIP-L/14).
_base_ = ['../stage2/tgrip.py', '../models/tgrip_official.py',
          '../datasets/official_pipelines.py']

model = _base_.official_model
train_dataloader = dict(dataset=dict(pipeline=_base_.official_train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=_base_.official_test_pipeline))
test_dataloader = val_dataloader
# IoU / VPQ only: their test pipeline loads no teacher targets (the semantic metric of the stage-2
# recipe would need a cache of their teacher for the val split)
test_evaluator = dict(_delete_=True, type='BEVInstanceMetric')
# the converted checkpoint (tools/model_converters/tgrip_official_to_mmengine.py); fine-tuning
# starts from it, there is no stage 1
stage1_config = None
load_from = None
