# Teacher ablation: the SigLIP2 ViT-B/16 image teacher (768-d), long range (±50 m at 0.5 m, 200 x
# 200 cells).
# Paper: Table II "SigLIP2-B/16", long range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
_base_ = ['../../_base_/stage2/tgrip_long.py',
          '../../_base_/teachers/siglip2_b16.py']
