# Stage 2 (./tgrip.py), long range (±50 m at 0.5 m, 200 x 200 cells), WITHOUT a teacher.
_base_ = ['./tgrip.py', '../ranges/long.py']

# Stage-1 initialisation: written by the StageCheckpointHook of `stage1_config` when it ends
# (tools/train.py stops with a hint if the file is missing).
stage1_config = 'configs/baseline_long.py'
load_from = 'work_dirs/baseline_long/stage1.pth'
