# Table II "CLIP-B/32", short range.
_base_ = ['../../_base_/stage2/tgrip_short.py',
          '../../_base_/teachers/clip_b32.py']
