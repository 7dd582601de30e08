# The authors' released TGRIP_visual_CLIPB16.ckpt (CLIP-B/16 teacher, long range), converted with
# tools/model_converters/tgrip_official_to_mmengine.py (projects/TGRIP/README.md).
_base_ = ['../_base_/official/tgrip_official.py', '../_base_/ranges/long.py',
          '../_base_/teachers/clip_b16.py']
