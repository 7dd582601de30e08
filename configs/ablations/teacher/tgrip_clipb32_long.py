# Table II "CLIP-B/32", long range.
_base_ = ['../../_base_/stage2/tgrip_long.py',
          '../../_base_/teachers/clip_b32.py']
