# TGRIP, CLIP ViT-L/14 teacher, long range: Tables I and II.
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_l14.py']
