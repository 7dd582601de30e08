# Stage 2 of the paper without a range or a teacher: the baseline plus the semantic head,
# loaded from stage 1 (docs/train_test.md). The head's width and the semantic-GT transform's
# teacher and cache are late-bound from `semantic_teacher` / `semantic_cache`.
_base_ = ['../datasets/nus_bev.py', '../models/tgrip.py',
          '../schedules/onecycle_40e_finetune.py', '../default_runtime.py']

# 'auto': the head runs only for batches with teacher targets (the test split, not validation)
model = dict(semantic_head=_base_.semantic_head, test_cfg=dict(semantic='auto'))
train_pipeline = [
    *_base_.train_pipeline[:-1],
    dict(type='LoadSemanticTargets'),
    _base_.train_pipeline[-1],
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
# the test split also loads teacher targets, for the semantic metric (docs/metrics.md)
test_pipeline = [
    *_base_.test_pipeline[:-1],
    dict(type='LoadSemanticTargets'),
    _base_.test_pipeline[-1],
]
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_evaluator = [dict(type='BEVInstanceMetric'), dict(type='BEVSemanticMetric', threshold=None)]
