# Teacher ablation: the CLIP ViT-B/32 image teacher (512-d), long range (±50 m at 0.5 m, 200 x 200
# cells).
# Paper: Table II "CLIP-B/32", long range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
_base_ = ['../../_base_/stage2/tgrip_long.py',
          '../../_base_/teachers/clip_b32.py']
