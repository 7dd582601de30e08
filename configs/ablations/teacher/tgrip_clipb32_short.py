# Teacher ablation: the CLIP ViT-B/32 image teacher (512-d), short range (±15 m at 0.15 m, 200 x
# 200 cells; centre NMS kernel 13).
# Paper: Table II "CLIP-B/32", short range. The stage-2 recipe with this teacher (nothing else
# changes: the ablation is the teacher file).
_base_ = ['../../_base_/stage2/tgrip_short.py',
          '../../_base_/teachers/clip_b32.py']
