# Stage 2, long range, without a teacher.
_base_ = ['./tgrip.py', '../ranges/long.py']

stage1_config = 'configs/baseline_long.py'
load_from = 'work_dirs/baseline_long/stage1.pth'
