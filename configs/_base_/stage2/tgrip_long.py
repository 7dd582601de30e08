# Stage 2 of the paper's recipe, long range (±50 m at 0.5 m, 200 x 200 cells), WITHOUT a teacher:
# a config adds one from _base_/teachers/ (or re-binds `semantic_teacher` / `semantic_cache`).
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
_base_ = ['../datasets/nus_bev_long.py', '../models/tgrip.py',
          '../schedules/onecycle_40e_finetune.py', '../default_runtime.py']

model = dict(bev_grid=_base_.bev_grid, postprocess=dict(nms_kernel=_base_.nms_kernel),
             semantic_head=_base_.semantic_head)
# Teacher targets of the present frame, right after GenerateBEVTargets (training only).
train_pipeline = [
    *_base_.train_pipeline[:-1],  # images, augmentation, GenerateBEVTargets
    dict(type='LoadSemanticTargets'),  # teacher, cache_root, embed_dim: late-bound
    _base_.train_pipeline[-1],  # PackBEVInputs
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

# Stage-1 initialisation: written by the StageCheckpointHook of `stage1_config` when it ends
# (tools/train.py stops with a hint if the file is missing).
stage1_config = 'configs/baseline_long.py'
load_from = 'work_dirs/baseline_long/stage1.pth'
