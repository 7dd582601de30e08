# Stage 2 (./tgrip.py), short range (±15 m at 0.15 m, 200 x 200 cells), WITHOUT a teacher.
_base_ = ['./tgrip.py', '../ranges/short.py']

stage1_config = 'configs/baseline_short.py'  # as ./tgrip_long.py
load_from = 'work_dirs/baseline_short/stage1.pth'
