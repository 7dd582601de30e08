# The authors' released TGRIP_visual_CLIPL14_short.ckpt (CLIP-L/14 teacher, short range), converted with
# tools/model_converters/tgrip_official_to_mmengine.py (projects/TGRIP/README.md).
_base_ = ['../_base_/official/tgrip_official.py', '../_base_/ranges/short.py',
          '../_base_/teachers/clip_l14.py']
