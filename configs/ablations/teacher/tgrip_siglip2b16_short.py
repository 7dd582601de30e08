# Teacher ablation: the SigLIP2 ViT-B/16 image teacher (768-d), short range (±15 m at 0.15 m, 200 x
# 200 cells; centre NMS kernel 13).
# Paper: Table II "SigLIP2-B/16", short range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
_base_ = ['../../_base_/stage2/tgrip_short.py',
          '../../_base_/teachers/siglip2_b16.py']
