# The authors' released TGRIP_visual_CLIPB16_short.ckpt (CLIP-B/16 teacher, short range), converted with
# tools/model_converters/tgrip_official_to_mmengine.py (projects/TGRIP/README.md).
_base_ = ['../_base_/official/tgrip_official.py', '../_base_/ranges/short.py',
          '../_base_/teachers/clip_b16.py']
