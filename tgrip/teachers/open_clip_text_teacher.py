"""The text-class cue ("Text Class"): every vehicle gets its category prompt's text embedding."""
from typing import Optional, Sequence

from torch import Tensor

from tgrip.registry import TEACHERS
from .prompted_open_clip_teacher import PromptedOpenCLIPTeacher

__all__ = ['OpenCLIPTextTeacher']


@TEACHERS.register_module()
class OpenCLIPTextTeacher(PromptedOpenCLIPTeacher):
    """Frozen open_clip text tower: category -> L2-normalised embedding of its prompt.

    No crops are used (``needs_crops = False``), so every kept annotation gets an embedding,
    whether a camera sees it or not. The prompt map defaults to
    :data:`tgrip.teachers.prompts.CATEGORY_PROMPTS` ("a photo of a car", ...); an annotation whose
    category has no prompt is an error. Use the same ``model_name`` / ``pretrained`` as the image
    teacher of a comparison so the embeddings live in the same space.

    Args:
        prompts (dict, optional): category -> prompt; part of the identity.
        Others: see :class:`OpenCLIPTeacher`.
    """

    KIND = 'text'
    needs_crops = False

    @property
    def preprocess(self):
        return None

    def encode_annotations(self, pixels: Optional[Tensor], categories: Sequence[str]) -> Tensor:
        return self.encode_categories(categories)
