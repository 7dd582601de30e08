# The authors' TGRIP, short range (±15 m at 0.15 m; centre NMS kernel 13), for their released checkpoints: the stage-2
# long-range config with the model overrides of ../models/tgrip_official.py. A child adds the
# teacher (its width is the semantic head's: 512 for CLIP-B/16, 768 for CLIP-L/14).
_base_ = ['../stage2/tgrip_short.py', '../models/tgrip_official.py',
          '../datasets/official_pipelines.py']

model = _base_.official_model
train_dataloader = dict(dataset=dict(pipeline=_base_.official_train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=_base_.official_test_pipeline))
test_dataloader = val_dataloader
# the converted checkpoint (tools/model_converters/tgrip_official_to_mmengine.py); fine-tuning
# starts from it, there is no stage 1
stage1_config = None
load_from = None
