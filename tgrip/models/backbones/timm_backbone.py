"""A timm image backbone truncated to the feature stages a config asks for.

Hand-written wrapper around ``timm.create_model(..., features_only=True, out_indices=...)``.

Why not just call timm: its ``FeatureListNet`` does drop every module after the last requested
stage, but only *after* the whole classification model has been constructed and initialised
(measured for EfficientViT-L2: the 41.4 M-parameter stride-32 stage and the 14.6 M head are
allocated, randomly initialised, then thrown away). Here the model is built on the ``meta`` device
(no memory, no initialisation), timm truncates it, and only the surviving modules are materialised
on the CPU and initialised with their own ``reset_parameters()``. For models with no custom weight
init (EfficientViT: plain PyTorch defaults) this is bit-identical to timm's normal build under the
same seed, because modules are reset in construction order. Models that do use a custom init are
built normally unless a checkpoint overwrites every weight anyway (see ``build_on_meta``).

Weights never come from the network: ``pretrained`` is ``None`` (random init) or a local file.
"""
import os.path as osp
from typing import Dict, List, Optional, Sequence, Tuple

import timm
import torch
from mmengine.logging import print_log
from mmengine.model import BaseModule
from torch import Tensor

from tgrip.registry import MODELS
from ..utils.checkpointing import checkpoint_module, use_checkpoint

__all__ = ['TimmBackbone']

# timm families whose modules use PyTorch's default init (no init_weights / named_apply), so a
# meta-device build followed by reset_parameters() reproduces timm's own random init exactly.
_DEFAULT_INIT_FAMILIES = ('efficientvit_',)
# wrappers a checkpoint key may carry: DDP, a TGRIP model, this class.
_KEY_PREFIXES = ('module.', 'backbone.', 'model.')


@MODELS.register_module()
class TimmBackbone(BaseModule):
    """timm ``features_only`` backbone whose stages after ``max(out_indices)`` are never built.

    Args:
        model_name (str): timm model name, e.g. ``'efficientvit_l2'`` (paper) or
            ``'efficientvit_b0'`` (tests / demo). A pretrained tag suffix (``.r256_in1k``) is
            accepted and ignored: weights only come from ``pretrained``.
        out_indices (Sequence[int]): timm feature indices to return. For EfficientViT ``(1, 2)``
            = strides 8 and 16 (L2: 128 and 256 channels; b0: 32 and 64).
        pretrained (str, optional): ``None`` for random init, or a local checkpoint path
            (``.pth``/``.pt``/``.bin`` loaded with ``weights_only=True``, or ``.safetensors``).
            Accepts timm full-model keys (``stem.in_conv...``, ``stages.3...``, ``head...``),
            this wrapper's keys, and ``module.``/``backbone.`` prefixes. Loaded non-strictly; the
            missing/unexpected keys are logged.
        build_on_meta (bool, optional): build on the meta device so dropped stages are never
            allocated. ``None`` (default) = yes when ``pretrained`` is given or the model family is
            known to use default init; ``False`` = timm's normal build (the dropped stages exist
            briefly during construction and are freed before any forward).
        init_cfg (dict, optional): must be None: the weights are final after construction (use
            ``pretrained`` for a checkpoint), so a config's init_cfg would be silently ignored.
        with_cp (bool): activation checkpointing of the whole network in training
            (:func:`tgrip.models.utils.checkpointing.checkpoint_module`: recomputed in the
            backward pass, batch-norm statistics updated once). Default False.
        **timm_kwargs: extra ``timm.create_model`` arguments (e.g. ``drop_path_rate``).

    Attributes:
        out_channels (tuple[int]): channels of each returned map.
        strides (tuple[int]): stride (reduction) of each returned map.
    """

    def __init__(self,
                 model_name: str = 'efficientvit_l2',
                 out_indices: Sequence[int] = (1, 2),
                 pretrained: Optional[str] = None,
                 build_on_meta: Optional[bool] = None,
                 init_cfg: Optional[dict] = None,
                 with_cp: bool = False,
                 **timm_kwargs) -> None:
        if init_cfg is not None:
            raise ValueError('TimmBackbone: init_cfg is not supported; pass a local checkpoint '
                             'as pretrained=PATH (or None for random init)')
        super().__init__()
        self.model_name = model_name
        self.out_indices = tuple(int(i) for i in out_indices)
        if pretrained is not None and not osp.isfile(pretrained):
            # fail before building anything, with the fix in the message
            raise FileNotFoundError(
                f"TimmBackbone: pretrained checkpoint '{pretrained}' not found. Download the timm "
                f"weights of '{model_name}' (e.g. the hub's model.safetensors or "
                f"pytorch_model.bin) on a machine with network access and put the file at that "
                f"path (conventionally under checkpoints/), or set pretrained=None for a random "
                f"init.")
        if build_on_meta is None:
            arch = model_name.split('.')[0]
            build_on_meta = pretrained is not None or arch.startswith(_DEFAULT_INIT_FAMILIES)
        self.model = self._build(build_on_meta, timm_kwargs)
        self.with_cp = bool(with_cp)
        info = self.model.feature_info
        self.out_channels: Tuple[int, ...] = tuple(info.channels())
        self.strides: Tuple[int, ...] = tuple(info.reduction())
        if pretrained is not None:
            self.load_pretrained(pretrained)

    def _build(self, on_meta: bool, timm_kwargs: dict) -> torch.nn.Module:
        kwargs = dict(timm_kwargs)
        # never a hub download, whatever the config passes through
        kwargs.update(pretrained=False, features_only=True, out_indices=self.out_indices)
        if not on_meta:
            return timm.create_model(self.model_name, **kwargs)
        with torch.device('meta'):
            model = timm.create_model(self.model_name, **kwargs)
        model.to_empty(device='cpu')
        uninitialised = []
        for name, module in model.named_modules():
            own = list(module.parameters(recurse=False)) + list(module.buffers(recurse=False))
            if hasattr(module, 'reset_parameters'):
                module.reset_parameters()
            elif own:
                uninitialised.append(name)
        if uninitialised:
            # a module we cannot re-initialise: never leave garbage from to_empty() in place
            print_log(f'TimmBackbone: {self.model_name} has modules without reset_parameters '
                      f'({uninitialised[:3]}...); falling back to timm\'s normal build.',
                      logger='current')
            return timm.create_model(self.model_name, **kwargs)
        return model

    def init_weights(self) -> None:
        """No-op: the weights are final after construction (random init or ``pretrained``)."""

    def load_pretrained(self, path: str) -> Dict[str, List[str]]:
        """Load a local checkpoint non-strictly and log what did not match.

        Returns:
            dict: ``missing`` (ours, not in the file), ``unexpected`` (in the file, unmatched),
            ``dropped`` (stages/head of the full model that this truncated backbone never builds)
            and ``mismatched`` (shape differs) key lists.
        """
        if not osp.isfile(path):
            raise FileNotFoundError(f"TimmBackbone: pretrained checkpoint '{path}' not found.")
        from tgrip.utils.checkpoint import load_weights_file
        state = load_weights_file(path)  # weights-only: cannot run code
        for wrapper in ('state_dict', 'model'):
            if isinstance(state, dict) and isinstance(state.get(wrapper), dict):
                state = state[wrapper]
        own = self.model.state_dict()
        # keys of the full timm model (built on meta: free) tell "a stage we never build" apart
        # from a genuinely foreign key
        with torch.device('meta'):
            full_keys = set(timm.create_model(self.model_name, pretrained=False).state_dict())
        mapped, unexpected, dropped, mismatched = {}, [], [], []
        for key, value in state.items():
            target = self._match_key(key, own)
            if target is None:
                bare = self._strip_prefixes(key)
                (dropped if bare in full_keys else unexpected).append(key)
            elif own[target].shape != value.shape:
                mismatched.append(key)
            else:
                mapped[target] = value
        missing = [k for k in own if k not in mapped]
        self.model.load_state_dict(mapped, strict=False)
        print_log(f"TimmBackbone: loaded {len(mapped)}/{len(own)} tensors from '{path}'; "
                  f'missing {len(missing)}: {missing[:5]}, unexpected {len(unexpected)}: '
                  f'{unexpected[:5]}, shape-mismatched {len(mismatched)}: {mismatched[:5]}, '
                  f'skipped {len(dropped)} of stages not built.', logger='current')
        return dict(missing=missing, unexpected=unexpected, dropped=dropped,
                    mismatched=mismatched)

    @staticmethod
    def _match_key(key: str, own: Dict[str, Tensor]) -> Optional[str]:
        """Our key for a checkpoint key, or None.

        Wrapper prefixes are stripped; timm's features_only flattens top-level Sequentials
        (``stem.in_conv`` -> ``stem_in_conv``, ``stages.0`` -> ``stages_0``).
        """
        candidates = [key]
        while candidates[-1].startswith(_KEY_PREFIXES):
            candidates.append(candidates[-1].split('.', 1)[1])
        for cand in candidates:
            if cand in own:
                return cand
            flat = cand.replace('.', '_', 1)
            if flat in own:
                return flat
        return None

    @staticmethod
    def _strip_prefixes(key: str) -> str:
        while key.startswith(_KEY_PREFIXES):
            key = key.split('.', 1)[1]
        return key

    def forward(self, imgs: Tensor) -> List[Tensor]:
        """Args:
            imgs (Tensor): (B·N, 3, H, W) normalised images.

        Returns:
            list[Tensor]: one (B·N, out_channels[i], H / strides[i], W / strides[i]) map per
            ``out_indices`` entry (sizes rounded up for odd inputs).
        """
        if imgs.dim() != 4:
            raise ValueError(f'TimmBackbone expects (B*N, 3, H, W) images, got {tuple(imgs.shape)}')
        if use_checkpoint(self, self.with_cp):
            return list(checkpoint_module(self.model, imgs))
        return list(self.model(imgs))
