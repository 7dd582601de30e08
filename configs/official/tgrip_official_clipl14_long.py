# The authors' released TGRIP_visual_CLIPL14.ckpt (CLIP-L/14 teacher, long range), converted with
# tools/model_converters/tgrip_official_to_mmengine.py (projects/TGRIP/README.md).
_base_ = ['../_base_/official/tgrip_official.py', '../_base_/ranges/long.py',
          '../_base_/teachers/clip_l14.py']
