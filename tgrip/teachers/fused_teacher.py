"""The "Visual + Class" cue: an annotation's crop embedding fused with its category prompt's."""
from typing import Dict, Mapping, Optional, Sequence

import torch.nn.functional as F
from torch import Tensor

from tgrip.registry import TEACHERS
from .open_clip_teacher import OpenCLIPTeacher
from .prompts import CATEGORY_PROMPTS, prompts_hash, resolve_prompts

__all__ = ['FusedTeacher']


@TEACHERS.register_module()
class FusedTeacher(OpenCLIPTeacher):
    """Visual + class: ``normalize((normalize(v) + normalize(t)) / 2)``.

    ``v`` is the open_clip image embedding of the annotation's crop, ``t`` the text embedding of
    its category prompt, both from the *same* open_clip model (one set of weights, image and text
    towers). Each is normalised first so that neither dominates (the authors' disabled fusion
    averaged a unit visual vector with an unnormalised text vector); the mean
    is then normalised again so the cached vectors are unit-norm like every other teacher's.

    Args:
        prompts (dict, optional): category -> prompt (default
            :data:`tgrip.teachers.prompts.CATEGORY_PROMPTS`); part of the identity.
        Others: see :class:`OpenCLIPTeacher`.
    """

    KIND = 'fused'
    needs_crops = True

    def __init__(self, model_name: str, pretrained: Optional[str] = None,
                 prompts: Optional[Mapping[str, str]] = None, **kwargs):
        super().__init__(model_name, pretrained, prompts=prompts, **kwargs)
        self.prompts: Dict[str, str] = resolve_prompts(prompts)

    @classmethod
    def _identity_extra(cls, prompts=None, **extra) -> str:
        super()._identity_extra(**extra)
        return f', fusion=mean-of-unit, prompts={prompts_hash(resolve_prompts(prompts))}'

    @classmethod
    def _slug_extra(cls, prompts=None, **extra) -> str:
        resolved = resolve_prompts(prompts)
        return '' if resolved == CATEGORY_PROMPTS else f'prompts-{prompts_hash(resolved)}'

    def encode_annotations(self, pixels: Optional[Tensor], categories: Sequence[str]) -> Tensor:
        if pixels is None:
            raise ValueError('FusedTeacher needs the crops')
        if len(categories) != pixels.shape[0]:
            raise ValueError(f'FusedTeacher: {pixels.shape[0]} crops but {len(categories)} '
                             'categories')
        visual = self.encode_pixels(pixels)
        text = self.encode_categories(categories).to(visual.device)
        return F.normalize(F.normalize(visual, dim=-1) + F.normalize(text, dim=-1), dim=-1)
