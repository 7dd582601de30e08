# Stage 1 / the baseline ("Baseline - BEVPredFormer", the ✗ rows of Tables I-III), long range
# (±50 m at 0.5 m, 200 x 200 cells): the TGRIP network without the semantic head.
#
# Recipe (paper §IV, docs/authors_model.md): AdamW wd 1e-7, OneCycle max lr 3e-4 from max/3 with 5 %
# warm-up and linear decay to max/60, 70 epochs, gradient-norm clip 5, effective batch 16 =
# 2 per GPU x 8 GPUs:
#     bash tools/dist_train.sh configs/baseline_long.py 8
# On fewer GPUs keep the effective batch with accumulation, e.g. 2 GPUs:
#     bash tools/dist_train.sh configs/baseline_long.py 2 --cfg-options \
#         optim_wrapper.accumulative_counts=4
# Checkpoints: the best by bev/vpq (best_bev_vpq_epoch_N.pth) and the latest; when training
# ends, StageCheckpointHook writes work_dirs/baseline_long/stage1.pth (the best weights, without
# loss weights), which the stage-2 configs (tgrip_*_long.py) load.
_base_ = ['./_base_/datasets/nus_bev.py', './_base_/ranges/long.py', './_base_/models/tgrip.py',
          './_base_/schedules/onecycle_70e.py', './_base_/default_runtime.py']

custom_hooks = [dict(type='StageCheckpointHook', filename='stage1.pth')]
