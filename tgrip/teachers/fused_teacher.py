"""The "Visual + Class" cue: an annotation's crop embedding fused with its category prompt's."""
from typing import Optional, Sequence

import torch.nn.functional as F
from torch import Tensor

from tgrip.registry import TEACHERS
from .prompted_open_clip_teacher import PromptedOpenCLIPTeacher

__all__ = ['FusedTeacher']


@TEACHERS.register_module()
class FusedTeacher(PromptedOpenCLIPTeacher):
    """Visual + class: ``normalize((normalize(v) + normalize(t)) / 2)``.

    ``v`` is the open_clip image embedding of the annotation's crop, ``t`` the text embedding of
    its category prompt, both from the *same* open_clip model (one set of weights, image and text
    towers). Each is normalised first so that neither dominates (the authors' disabled fusion
    averaged a unit visual vector with an unnormalised text vector); the mean
    is then normalised again so the cached vectors are unit-norm like every other teacher's.

    Args:
        prompts (dict, optional): category -> prompt (default
            :data:`tgrip.teachers.prompts.CATEGORY_PROMPTS`); part of the identity
            (:class:`PromptedOpenCLIPTeacher`).
        Others: see :class:`OpenCLIPTeacher`.
    """

    KIND = 'fused'
    needs_crops = True

    IDENTITY_PREFIX = ', fusion=mean-of-unit'

    def encode_annotations(self, pixels: Optional[Tensor], categories: Sequence[str]) -> Tensor:
        if pixels is None:
            raise ValueError('FusedTeacher needs the crops')
        if len(categories) != pixels.shape[0]:
            raise ValueError(f'FusedTeacher: {pixels.shape[0]} crops but {len(categories)} '
                             'categories')
        visual = self.encode_pixels(pixels)
        text = self.encode_categories(categories).to(visual.device)
        return F.normalize(F.normalize(visual, dim=-1) + F.normalize(text, dim=-1), dim=-1)
