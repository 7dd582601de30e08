# Table II "SigLIP2-B/16", short range.
_base_ = ['../../_base_/stage2/tgrip_short.py',
          '../../_base_/teachers/siglip2_b16.py']
