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

model = dict(semantic_head=_base_.semantic_head)
# Teacher targets of the present frame, right after GenerateBEVTargets (training only; the
# pipelines do not depend on the range, so this one splice serves both).
train_pipeline = [
    *_base_.train_pipeline[:-1],  # images, augmentation, GenerateBEVTargets
    dict(type='LoadSemanticTargets'),  # teacher, cache_root, embed_dim: late-bound
    _base_.train_pipeline[-1],  # PackBEVInputs
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
