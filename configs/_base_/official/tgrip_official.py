# The authors' TGRIP without a range or a teacher: the stage-2 recipe, their forward and their
# image preprocessing. No stage 1: fine-tuning loads a converted checkpoint.
_base_ = ['../stage2/tgrip.py', '../models/tgrip_official.py',
          '../datasets/official_pipelines.py']

model = _base_.official_model
model.bev_neck.in_channels = _base_._dim_
train_dataloader = dict(dataset=dict(pipeline=_base_.official_train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=_base_.official_test_pipeline))
test_dataloader = val_dataloader
test_evaluator = dict(_delete_=True, type='BEVInstanceMetric')  # no teacher targets at test
stage1_config = None
load_from = None
