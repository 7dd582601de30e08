# Table II "SigLIP2-B/16", long range.
_base_ = ['../../_base_/stage2/tgrip_long.py',
          '../../_base_/teachers/siglip2_b16.py']
