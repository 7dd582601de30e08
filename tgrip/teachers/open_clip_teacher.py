"""Shared machinery of the open_clip teachers: weights resolution, preprocessing, identity, towers.

Weights (``pretrained``):

- ``None``: random initialisation, seeded by ``init_seed`` (identical in every process). Only
  meaningful for the tiny test model ``tgrip-tiny-random`` and for throughput measurements.
- a named open_clip tag (``open_clip.list_pretrained()``), e.g. ``'openai'``, ``'webli'``:
  open_clip fetches it through the Hugging Face cache, which needs a network the first time. In
  tests, CI and the demo it is never used.
- a local checkpoint file (an open_clip state dict, ``.bin`` / ``.pt`` / ``.safetensors``). The
  tag the weights correspond to is given by ``preprocess_tag`` (it fixes the preprocessing and
  QuickGELU); it may be left out when the model has a single tag.

Preprocessing is open_clip's own (``open_clip.create_model_and_transforms`` -> the eval
transform): resize to the tower's input size with the tag's interpolation / resize mode, centre
crop, tag mean / std. Crops handed to it are already square, so the centre crop cuts nothing.

OpenAI CLIP tags were trained with QuickGELU; the plain ``ViT-B-16`` / ``ViT-L-14`` configs use
GELU, so QuickGELU is switched on whenever the tag says so (open_clip otherwise only warns).

The identity string names the class, model, weights (tag, file name, or the random seed),
QuickGELU and the preprocessing; ``precision`` and ``device`` are left out on purpose (a cache
built in fp16 on a GPU is usable with an fp32 config).
"""
import logging
import os
import os.path as osp
import warnings
from contextlib import contextmanager
from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from .base_teacher import BaseSemanticTeacher, teacher_slug
from .prompts import CATEGORY_PROMPTS
from .tiny_clip import TINY_CLIP_NAME, register_tiny_clip

__all__ = ['OpenCLIPTeacher']

_PRECISIONS = ('fp32', 'fp16', 'bf16')
_WEIGHT_EXTS = ('.bin', '.pt', '.pth', '.safetensors', '.ckpt')


def _fmt(values) -> str:
    return '(' + ','.join(f'{float(v):.4f}' for v in values) + ')'


@contextmanager
def _quiet_open_clip():
    """Silence open_clip's "initialized randomly" warning for a deliberate random init."""
    logger = logging.getLogger('open_clip')
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _looks_like_path(value: str) -> bool:
    return (os.sep in value or '/' in value or value.startswith(('.', '~'))
            or value.lower().endswith(_WEIGHT_EXTS))


class OpenCLIPTeacher(BaseSemanticTeacher):
    """Base of the open_clip teachers (not registered: use the image / text / fused classes).

    Args:
        model_name (str): open_clip architecture (``open_clip.list_models()``), e.g.
            ``'ViT-B-16'``, ``'ViT-L-14'``, ``'ViT-B-16-SigLIP2'``, or ``'tgrip-tiny-random'``.
        pretrained (str, optional): named tag, local checkpoint file, or None (random init).
        precision (str): ``'fp32'`` | ``'fp16'`` | ``'bf16'`` weights; the half precisions are for
            GPUs (on CPU, fp16 falls back to fp32 with a warning).
        device (str, optional): default: the available accelerator (mmengine's
            ``get_device``), else the CPU.
        embed_dim (int, optional): the width the config expects; must equal the model's.
        preprocess_tag (str, optional): the tag whose preprocessing / QuickGELU a local
            checkpoint file uses (ignored for a named tag, which is its own).
        init_seed (int): seed of the random initialisation when ``pretrained`` is None.
        cache_dir (str, optional): open_clip download cache for named tags.
    """

    KIND = 'openclip'

    def __init__(self,
                 model_name: str,
                 pretrained: Optional[str] = None,
                 precision: str = 'fp32',
                 device: Optional[str] = None,
                 embed_dim: Optional[int] = None,
                 preprocess_tag: Optional[str] = None,
                 init_seed: int = 0,
                 cache_dir: Optional[str] = None,
                 **extra):
        super().__init__()
        self._described = self.describe(
            model_name=model_name, pretrained=pretrained, precision=precision, device=device,
            embed_dim=embed_dim, preprocess_tag=preprocess_tag, init_seed=init_seed,
            cache_dir=cache_dir, **extra)
        spec = self._described['spec']
        if precision not in _PRECISIONS:
            raise ValueError(f'{type(self).__name__}: precision must be one of {_PRECISIONS}, '
                             f'got {precision!r}')
        if device is None:
            from mmengine.device import get_device
            device = get_device()  # the available accelerator, else the CPU
        device = torch.device(device)
        if precision == 'fp16' and device.type == 'cpu':
            warnings.warn(f'{type(self).__name__}: fp16 on CPU is not supported well; using fp32')
            precision = 'fp32'
        self.model_name = model_name
        self.precision = precision
        self.model, self._preprocess = self._build(spec, precision, device, cache_dir)
        self.model.eval()
        self.model.requires_grad_(False)
        visual = getattr(self.model, 'visual', None)
        self._dtype = next(visual.parameters()).dtype if visual is not None else torch.float32
        self._tokenizer = None
        self.prompts = dict(CATEGORY_PROMPTS)  # subclasses may override
        self.eval()

    # -- identity (no weights needed) -------------------------------------------------------
    @classmethod
    def _spec(cls, model_name, pretrained, preprocess_tag, init_seed) -> dict:
        """What the arguments name, without loading anything (open_clip's config tables only)."""
        import open_clip
        from open_clip.pretrained import get_pretrained_cfg, list_pretrained_tags_by_model
        from open_clip.transform import PreprocessCfg
        if not isinstance(model_name, str) or not model_name:
            raise ValueError(f'{cls.__name__}: model_name must be an open_clip model name, got '
                             f'{model_name!r}')
        if model_name == TINY_CLIP_NAME:
            register_tiny_clip()
        model_cfg = open_clip.get_model_config(model_name)
        if model_cfg is None:
            close = [m for m in open_clip.list_models()
                     if model_name.lower().split('-')[0] in m.lower()][:12]
            raise ValueError(f'{cls.__name__}: open_clip has no model {model_name!r}; similar: '
                             f'{close} (see open_clip.list_models())')
        tags = list_pretrained_tags_by_model(model_name)
        if pretrained is None:
            kind, value = 'random', None
            label = f'random-init-seed{int(init_seed)}'
            tag = preprocess_tag
        elif not isinstance(pretrained, str) or not pretrained:
            raise ValueError(f'{cls.__name__}: pretrained must be None, a tag or a file path, '
                             f'got {pretrained!r}')
        elif get_pretrained_cfg(model_name, pretrained):
            kind, value, label, tag = 'tag', pretrained, pretrained, pretrained
        elif osp.isfile(osp.expanduser(pretrained)) or _looks_like_path(pretrained):
            kind, value = 'file', osp.expanduser(pretrained)
            label = 'file:' + osp.basename(value)
            tag = preprocess_tag
            if tag is None:
                if len(tags) != 1:
                    raise ValueError(
                        f'{cls.__name__}: for the local weights {pretrained!r} of {model_name}, '
                        f'say which open_clip tag they are (preprocess_tag=..., one of {tags}) '
                        'so that the preprocessing and QuickGELU match them')
                tag = tags[0]
        else:
            raise ValueError(f'{cls.__name__}: {pretrained!r} is neither a pretrained tag of '
                             f'{model_name} (known: {tags}) nor a local checkpoint file path')
        tag_cfg = {}
        if tag is not None:
            tag_cfg = get_pretrained_cfg(model_name, tag)
            if not tag_cfg:
                raise ValueError(f'{cls.__name__}: preprocess_tag {tag!r} is not a tag of '
                                 f'{model_name} (known: {tags})')
        defaults = PreprocessCfg()
        size = model_cfg.get('vision_cfg', {}).get('image_size', defaults.size)
        preprocess = dict(
            size=int(size if isinstance(size, int) else size[0]),
            mean=tuple(tag_cfg.get('mean', defaults.mean)),
            std=tuple(tag_cfg.get('std', defaults.std)),
            interpolation=tag_cfg.get('interpolation', defaults.interpolation),
            resize_mode=tag_cfg.get('resize_mode', defaults.resize_mode))
        quick_gelu = bool(tag_cfg.get('quick_gelu', False) or model_cfg.get('quick_gelu', False))
        return dict(model_name=model_name, model_cfg=model_cfg,
                    embed_dim=int(model_cfg['embed_dim']), weights_kind=kind,
                    weights=value, weights_label=label, tag=tag, preprocess=preprocess,
                    quick_gelu=quick_gelu, init_seed=int(init_seed))

    @classmethod
    def _identity_extra(cls, **extra) -> str:
        """Subclass part of the identity (e.g. the prompts)."""
        if extra:
            raise TypeError(f'{cls.__name__}: unexpected arguments {sorted(extra)}')
        return ''

    @classmethod
    def _slug_extra(cls, **extra) -> str:
        return ''

    @classmethod
    def describe(cls, model_name: str = None, pretrained: Optional[str] = None,
                 precision: str = 'fp32', device: Optional[str] = None,
                 embed_dim: Optional[int] = None, preprocess_tag: Optional[str] = None,
                 init_seed: int = 0, cache_dir: Optional[str] = None, **extra) -> dict:
        spec = cls._spec(model_name, pretrained, preprocess_tag, init_seed)
        if embed_dim is not None and int(embed_dim) != spec['embed_dim']:
            raise ValueError(f'{cls.__name__}: the config says embed_dim={embed_dim} but open_clip '
                             f"model {model_name} embeds to {spec['embed_dim']}")
        pp = spec['preprocess']
        gelu = '+quickgelu' if spec['quick_gelu'] else ''
        identity = (f"{cls.__name__}(model={model_name}{gelu}, "
                    f"weights={spec['weights_label']}, preprocess={pp['size']}px "
                    f"{pp['resize_mode']} {pp['interpolation']} mean={_fmt(pp['mean'])} "
                    f"std={_fmt(pp['std'])}{cls._identity_extra(**extra)})")
        slug = teacher_slug(cls.KIND, model_name, spec['weights_label'].replace('file:', 'file-'),
                            cls._slug_extra(**extra))
        return dict(identity=identity, embed_dim=spec['embed_dim'], slug=slug, spec=spec)

    # -- building -----------------------------------------------------------------------------
    def _build(self, spec, precision, device, cache_dir):
        import open_clip
        register_tiny_clip()
        pp = spec['preprocess']
        kwargs = dict(precision=precision, device=device, force_quick_gelu=spec['quick_gelu'],
                      image_mean=pp['mean'], image_std=pp['std'],
                      image_interpolation=pp['interpolation'], image_resize_mode=pp['resize_mode'],
                      pretrained_image=False, pretrained_text=False, cache_dir=cache_dir,
                      weights_only=True)  # a weights file is read without running code
        name, kind = spec['model_name'], spec['weights_kind']
        if kind == 'random':
            with torch.random.fork_rng(devices=[]), _quiet_open_clip():
                torch.manual_seed(spec['init_seed'])
                model, _, preprocess = open_clip.create_model_and_transforms(name, None, **kwargs)
        elif kind == 'file':
            path = spec['weights']
            if not osp.isfile(path):
                raise FileNotFoundError(
                    f'{type(self).__name__}: weights file {path!r} for open_clip model {name} does '
                    'not exist. Put the open_clip checkpoint (a state dict: .bin / .pt / '
                    f".safetensors) at that path, or set pretrained to a named tag of {name} "
                    f"(e.g. '{spec['tag']}'), which open_clip downloads where a network is "
                    'available.')
            model, _, preprocess = open_clip.create_model_and_transforms(name, path, **kwargs)
        else:
            tag = spec['weights']
            try:
                model, _, preprocess = open_clip.create_model_and_transforms(name, tag, **kwargs)
            except Exception as exc:  # offline, proxy, missing cache ...
                raise RuntimeError(
                    f"{type(self).__name__}: could not load the '{tag}' weights of {name}: {exc}. "
                    'A named tag is fetched into the Hugging Face cache and needs a network the '
                    f'first time (HF_HUB_OFFLINE={os.environ.get("HF_HUB_OFFLINE", "unset")}). '
                    'Fetch it once where there is a network, e.g. python -c "import open_clip; '
                    f"open_clip.create_model('{name}', pretrained='{tag}')\", or download the "
                    f"checkpoint file and set pretrained='/path/to/file', preprocess_tag='{tag}'."
                ) from exc
        return model, preprocess

    # -- encoding -----------------------------------------------------------------------------
    @property
    def preprocess(self):
        return self._preprocess

    @property
    def pad_fill(self):
        mean = self._described['spec']['preprocess']['mean']
        return tuple(int(round(255 * float(m))) for m in mean)

    @property
    def tokenizer(self):
        if self._tokenizer is None:
            import open_clip
            try:
                self._tokenizer = open_clip.get_tokenizer(self.model_name)
            except Exception as exc:
                raise RuntimeError(
                    f'{type(self).__name__}: the tokenizer of {self.model_name} could not be '
                    f'loaded ({exc}); Hugging Face tokenizers (e.g. SigLIP2) need a network the '
                    'first time, then they are read from the Hugging Face cache') from exc
        return self._tokenizer

    @torch.no_grad()
    def encode_pixels(self, pixels: Tensor) -> Tensor:
        if pixels.dim() != 4 or pixels.shape[1] != 3:
            raise ValueError(f'encode_pixels expects (B, 3, S, S), got {tuple(pixels.shape)}')
        x = pixels.to(device=self.device, dtype=self._dtype, non_blocking=True)
        return F.normalize(self.model.encode_image(x).float(), dim=-1)

    @torch.no_grad()
    def encode_texts(self, texts: Sequence[str]) -> Tensor:
        texts = list(texts)
        if not texts:
            return torch.zeros((0, self.embed_dim))
        tokens = self.tokenizer(texts).to(self.device)
        return F.normalize(self.model.encode_text(tokens).float(), dim=-1)
