"""The contract every semantic teacher follows, and the folder-safe name of a teacher.

A teacher turns vehicle observations into unit-norm embeddings, offline:
``tools/create_semantic_gt.py`` builds it from the config's ``semantic_teacher`` dict, feeds it
batches of crops (decoded and preprocessed in DataLoader workers with
:attr:`BaseSemanticTeacher.preprocess`) and the annotations' categories, and stores what
:meth:`BaseSemanticTeacher.encode_annotations` returns. At training time nothing is built:
:func:`describe_teacher` gives the identity string, the embedding width and the cache folder name
from the config dict alone (no weights, no network), which is what the semantic-GT transform
compares with the cache; it lives in :mod:`tgrip.utils.teacher_identity` (the late binding of
configs needs it below the teachers) and stays importable from here.
"""
import re
from typing import Callable, Dict, List, Optional, Sequence

import torch
from torch import Tensor, nn

from tgrip.utils.teacher_identity import describe_teacher

__all__ = ['BaseSemanticTeacher', 'describe_teacher', 'teacher_slug']


def teacher_slug(*parts: str) -> str:
    """A folder-safe name from ``parts``: joined with ``_``, anything but ``[A-Za-z0-9._-]``
    becomes ``-``."""
    text = '_'.join(str(p) for p in parts if p)
    return re.sub(r'[^A-Za-z0-9.\-_]+', '-', text).strip('-_') or 'teacher'


class BaseSemanticTeacher(nn.Module):
    """A frozen teacher: crops (and / or categories) -> L2-normalised embeddings (B, D).

    Subclasses implement :meth:`describe` (identity from the arguments alone), the
    :attr:`preprocess` callable (one PIL crop -> a (3, S, S) float tensor; picklable, it runs in
    DataLoader workers), :meth:`encode_pixels`, and optionally :meth:`encode_texts`.
    :meth:`encode_annotations` is what the cache stores; by default it is the visual embedding.

    Attributes:
        needs_crops (bool): whether :meth:`encode_annotations` looks at image crops. A teacher
            that does not (the text-class cue) gets an embedding for every kept annotation, seen
            by a camera or not.
    """

    needs_crops: bool = True

    def __init__(self):
        super().__init__()
        self._described: Optional[dict] = None
        # category -> prompt (text teachers fill it) and prompt -> (D,) embedding, each text
        # encoded once per teacher
        self.prompts: Dict[str, str] = {}
        self._by_prompt: Dict[str, Tensor] = {}

    # -- identity ---------------------------------------------------------------------------
    @classmethod
    def describe(cls, **kwargs) -> dict:
        """``dict(identity=str, embed_dim=int, slug=str)`` from constructor arguments alone."""
        raise NotImplementedError

    @property
    def identity(self) -> str:
        """Model, weights and preprocessing (what makes two teachers' embeddings comparable)."""
        return self._described['identity']

    @property
    def embed_dim(self) -> int:
        return int(self._described['embed_dim'])

    @property
    def slug(self) -> str:
        return self._described['slug']

    # -- frozen -----------------------------------------------------------------------------
    def train(self, mode: bool = True):
        """Teachers stay in eval mode (dropout / norm statistics frozen) whatever is asked."""
        return super().train(False)

    # -- encoding ---------------------------------------------------------------------------
    @property
    def preprocess(self) -> Optional[Callable]:
        """One square PIL crop -> (3, S, S) float tensor (None when crops are not used)."""
        return None

    @property
    def pad_fill(self):
        """RGB fill of the square padding (default: mid grey)."""
        return (128, 128, 128)

    @property
    def device(self) -> torch.device:
        for p in self.parameters():
            return p.device
        return torch.device('cpu')

    def encode_pixels(self, pixels: Tensor) -> Tensor:
        """(B, 3, S, S) preprocessed crops -> (B, D) float32 unit vectors."""
        raise NotImplementedError(f'{type(self).__name__} has no image tower')

    def encode_texts(self, texts: Sequence[str]) -> Tensor:
        """N strings -> (N, D) float32 unit vectors of the same embedding space."""
        raise NotImplementedError(f'{type(self).__name__} has no text tower')

    def encode_categories(self, categories: Sequence[str]) -> Tensor:
        """(B, D) float32 unit embeddings of the B categories' prompts (:attr:`prompts`), each
        prompt encoded once (:meth:`encode_texts`)."""
        categories = list(categories)
        missing = sorted({c for c in categories if c not in self.prompts})
        if missing:
            raise KeyError(f'{type(self).__name__}: no prompt for categories {missing}; known: '
                           f'{sorted(self.prompts)} (pass prompts=dict(...))')
        todo = sorted({self.prompts[c] for c in categories} - set(self._by_prompt))
        if todo:
            for prompt, emb in zip(todo, self.encode_texts(todo)):
                self._by_prompt[prompt] = emb
        if not categories:
            return torch.zeros((0, self.embed_dim), device=self.device)
        return torch.stack([self._by_prompt[self.prompts[c]] for c in categories])

    def encode_annotations(self, pixels: Optional[Tensor], categories: Sequence[str]) -> Tensor:
        """The stored embedding of B annotations: (B, D) float32 unit vectors.

        Args:
            pixels (Tensor, optional): (B, 3, S, S) preprocessed crops (None if not
                :attr:`needs_crops`).
            categories (Sequence[str]): the B annotations' categories.
        """
        if pixels is None:
            raise ValueError(f'{type(self).__name__} needs the crops')
        return self.encode_pixels(pixels)

    def encode_images(self, images) -> Tensor:
        """Crops as a list of PIL images / (H, W, 3) uint8 arrays, or a uint8 tensor (B, 3, H, W)
        -> (B, D) float32 unit vectors, with the teacher's own preprocessing."""
        return self.encode_pixels(self.preprocess_batch(images))

    def preprocess_batch(self, images) -> Tensor:
        """Apply :attr:`preprocess` to each crop; see :meth:`encode_images` for the inputs."""
        from PIL import Image
        import numpy as np
        if self.preprocess is None:
            raise ValueError(f'{type(self).__name__} does not use image crops')
        if isinstance(images, Tensor):
            if images.dtype != torch.uint8 or images.dim() != 4 or images.shape[1] != 3:
                raise ValueError('a tensor batch of crops must be uint8 (B, 3, H, W), got '
                                 f'{images.dtype} {tuple(images.shape)}')
            images = [img.permute(1, 2, 0).cpu().numpy() for img in images]
        out: List[Tensor] = []
        for img in images:
            if isinstance(img, np.ndarray):
                if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                    raise ValueError('an array crop must be uint8 (H, W, 3) RGB, got '
                                     f'{img.dtype} {img.shape}')
                img = Image.fromarray(img)
            out.append(self.preprocess(img))
        if not out:
            raise ValueError('encode_images got no crops')
        return torch.stack(out)
