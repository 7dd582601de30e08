# The authors' released checkpoint, CLIP-L/14, long range (docs/official_checkpoints.md).
_base_ = ['../_base_/official/tgrip_official.py', '../_base_/ranges/long.py',
          '../_base_/teachers/clip_l14.py']
