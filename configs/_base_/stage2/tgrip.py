# Stage 2 of the paper's recipe, WITHOUT a range and WITHOUT a teacher: ./tgrip_long.py and
# ./tgrip_short.py add the range and the stage-1 checkpoint, a config adds a teacher from
# _base_/teachers/ (or re-binds `semantic_teacher` / `semantic_cache`).
# Initialised from the stage-1 baseline (`load_from`; the semantic head and the learned loss
# weights start fresh, nothing is frozen, optimizer and schedule restart), adds the semantic head
# + SemanticCosineLoss, AdamW + OneCycle at max lr 3e-5 for 40 epochs, effective batch 16 (2 per
# GPU x 8 GPUs), gradient clip 5; the best checkpoint by bev/vpq. The head is training-only
# (tools/export.py drops it).
#
# Late binding (tgrip/utils/semantic_refs.py, run by every tool after --cfg-options): the head's
# out_channels and the semantic-GT transform's teacher / cache_root / embed_dim are left unset
# here and filled from the top-level `semantic_teacher` (its width from the teacher's describe())
# and `semantic_cache`, so a child config or a --cfg-options that changes the teacher changes all
# of them.
_base_ = ['../datasets/nus_bev.py', '../models/tgrip.py',
          '../schedules/onecycle_40e_finetune.py', '../default_runtime.py']

# test_cfg.semantic='auto': predict runs the semantic head for batches that carry teacher targets
# (the test pipeline below), not for validation during training (no targets: no cost).
model = dict(semantic_head=_base_.semantic_head, test_cfg=dict(semantic='auto'))
# Teacher targets of the present frame, right after GenerateBEVTargets (training only; the
# pipelines do not depend on the range, so this one splice serves both).
train_pipeline = [
    *_base_.train_pipeline[:-1],  # images, augmentation, GenerateBEVTargets
    dict(type='LoadSemanticTargets'),  # teacher, cache_root, embed_dim: late-bound
    _base_.train_pipeline[-1],  # PackBEVInputs
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
# tools/test.py: IoU / VPQ and the semantic metrics (BEVSemanticMetric, keys sem/*: cosine to
# the teacher target, nearest class prompt per vehicle cell, per-prompt IoU above the teacher's
# `semantic_iou_threshold`, late-bound like the cache) on the test split, whose pipeline loads the
# teacher targets of the present frame (tools/create_semantic_gt.py encodes train and val).
# Validation keeps the instance metric only.
test_pipeline = [
    *_base_.test_pipeline[:-1],
    dict(type='LoadSemanticTargets'),
    _base_.test_pipeline[-1],
]
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_evaluator = [dict(type='BEVInstanceMetric'), dict(type='BEVSemanticMetric', threshold=None)]
