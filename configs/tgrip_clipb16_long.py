# TGRIP, CLIP ViT-B/16 teacher, long range: Tables I, II and III "Visual".
_base_ = ['./_base_/stage2/tgrip_long.py', './_base_/teachers/clip_b16.py']
