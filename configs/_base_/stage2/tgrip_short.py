# Stage 2, short range, without a teacher.
_base_ = ['./tgrip.py', '../ranges/short.py']

stage1_config = 'configs/baseline_short.py'
load_from = 'work_dirs/baseline_short/stage1.pth'
