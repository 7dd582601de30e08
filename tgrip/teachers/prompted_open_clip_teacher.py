"""The prompt handling that the open_clip teachers with a text part share."""
from typing import Mapping, Optional

from .open_clip_teacher import OpenCLIPTeacher
from .prompts import CATEGORY_PROMPTS, prompts_hash, resolve_prompts

__all__ = ['PromptedOpenCLIPTeacher']


class PromptedOpenCLIPTeacher(OpenCLIPTeacher):
    """An :class:`OpenCLIPTeacher` whose embeddings depend on a category -> prompt map.

    The map (default :data:`tgrip.teachers.prompts.CATEGORY_PROMPTS`) is part of the identity,
    so a cache written with other prompts is refused; a non-default map also names the slug.
    Not registered: :class:`OpenCLIPTextTeacher` and :class:`FusedTeacher` are the teachers.

    Args:
        prompts (dict, optional): category -> prompt.
        Others: see :class:`OpenCLIPTeacher`.
    """

    #: text that comes before the prompts' hash in the identity (the cue's own settings)
    IDENTITY_PREFIX = ''

    def __init__(self, model_name: str, pretrained: Optional[str] = None,
                 prompts: Optional[Mapping[str, str]] = None, **kwargs):
        super().__init__(model_name, pretrained, prompts=prompts, **kwargs)
        self.prompts = resolve_prompts(prompts)

    @classmethod
    def _identity_extra(cls, prompts=None, **extra) -> str:
        super()._identity_extra(**extra)  # refuses unknown arguments
        return f'{cls.IDENTITY_PREFIX}, prompts={prompts_hash(resolve_prompts(prompts))}'

    @classmethod
    def _slug_extra(cls, prompts=None, **extra) -> str:
        resolved = resolve_prompts(prompts)
        return '' if resolved == CATEGORY_PROMPTS else f'prompts-{prompts_hash(resolved)}'
