# TGRIP, CLIP ViT-B/16 teacher, short range: Tables I, II and III "Visual".
_base_ = ['./_base_/stage2/tgrip_short.py', './_base_/teachers/clip_b16.py']
