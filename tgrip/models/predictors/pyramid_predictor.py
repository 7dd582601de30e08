"""Encoder / predictor / decoder pyramid that maps T_in BEV frames to T_out future frames.

Hand-written from the authors' structure (PowerBEV's "STconv", as used by the
authors for every task head). Time is folded into channels throughout: a level of C_i channels
carries C_i·T_in (encoder) or C_i·T_out (predictor / decoder) channels.

- Encoder: per level i, ``num_blocks`` :class:`PyramidResBlock` s, the first changing
  C_{i-1}·T_in -> C_i·T_in, the last of stride 2; the outputs at H/2 .. H/32 are the levels.
- Predictor (per level): ``num_predictor_blocks`` blocks, T_in -> T_out in the middle one
  (C·T_in, C·T_in, C·T_out, C·T_out, C·T_out for 5 blocks).
- Decoder: coarsest to finest, each stage concatenates the previous output (for the coarsest
  stage: the coarsest level itself, as the authors do) with the level, then an up-sampling block
  and ``num_blocks - 1`` plain blocks. Channels run mid[-2], ..., mid[0], out_channels.

Odd sizes: stride-2 convs (k3, p1) give ceil(H/2) and the transposed convs give exactly 2H, which
is index-aligned with the finer level (output cell k of the upsampled map sits on cell k of the
level it was downsampled from), so the one surplus row/column is *cropped* (never padded), e.g.
200 -> 100 -> 50 -> 25 -> 13 -> 7 -> 14|13 -> 26|25 -> 50 -> 100 -> 200. The authors resize with
bilinear interpolation instead, which shifts the features by a fraction of a cell.

20 547 696 parameters at the paper config (C = 128, out 64, 3 -> 6, mid 16/24/32/48/64).
"""
from typing import Optional, Sequence

import torch
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS

from ..utils.checkpointing import checkpoint_module, use_checkpoint
from .pyramid_res_block import PyramidResBlock

__all__ = ['PyramidPredictor']


def _match_size(x: Tensor, size: Sequence[int]) -> Tensor:
    """Crop (or zero-pad) the bottom/right of ``x`` to the spatial ``size``."""
    h, w = x.shape[-2:]
    if (h, w) == tuple(size):
        return x
    x = x[..., :size[0], :size[1]]
    pad_h, pad_w = size[0] - x.shape[-2], size[1] - x.shape[-1]
    if pad_h or pad_w:
        x = nn.functional.pad(x, (0, pad_w, 0, pad_h))
    return x


@MODELS.register_module()
class PyramidPredictor(BaseModule):
    """Spatio-temporal pyramid: (B, T_in, C, H, W) -> (B, T_out, out_channels, H, W).

    Args:
        in_channels (int): C. Default 128.
        out_channels (int): output channels per frame. Default 64.
        in_frames (int): T_in. Default 3.
        out_frames (int): T_out. Default 6.
        mid_channels (Sequence[int]): per-level channels per frame. Default (16, 24, 32, 48, 64).
        num_blocks (int): blocks per encoder / decoder stage. Default 3.
        num_predictor_blocks (int): blocks per level of the predictor. Default 5.
        norm_cfg (dict), act_cfg (dict): of every block (BN, LeakyReLU).
        with_cp (bool): activation checkpointing of every block in training (recomputed in the
            backward pass; same results, batch-norm statistics updated once). Default False.
        skip_resize (str): how a decoder output is fitted to the next level: ``'crop'`` (default,
            see the module docstring) or ``'bilinear'`` (bilinear resize, align_corners=True, the
            authors' STconv).
        down_shortcut (str): of the stride-2 blocks, see :class:`PyramidResBlock`.
    """

    def __init__(self,
                 in_channels: int = 128,
                 out_channels: int = 64,
                 in_frames: int = 3,
                 out_frames: int = 6,
                 mid_channels: Sequence[int] = (16, 24, 32, 48, 64),
                 num_blocks: int = 3,
                 num_predictor_blocks: int = 5,
                 norm_cfg: dict = dict(type='BN'),
                 act_cfg: dict = dict(type='LeakyReLU', negative_slope=0.01),
                 skip_resize: str = 'crop',
                 down_shortcut: str = 'maxpool3',
                 with_cp: bool = False,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.with_cp = bool(with_cp)
        if skip_resize not in ('crop', 'bilinear'):
            raise ValueError("PyramidPredictor: skip_resize must be 'crop' or 'bilinear', got "
                             f'{skip_resize!r}')
        self.skip_resize = skip_resize
        if num_blocks < 1 or num_predictor_blocks < 1 or not mid_channels:
            raise ValueError('PyramidPredictor: need >= 1 level and >= 1 block per stage')
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.in_frames = in_frames
        self.out_frames = out_frames
        self.mid_channels = tuple(mid_channels)

        def block(cin, cout, resample=None):
            return PyramidResBlock(cin, cout, resample, norm_cfg=norm_cfg, act_cfg=act_cfg,
                                   down_shortcut=down_shortcut)

        t_in, t_out = in_frames, out_frames
        self.encoder = nn.ModuleList()
        prev = in_channels
        for c in self.mid_channels:
            self.encoder.append(nn.Sequential(*[
                block((prev if k == 0 else c) * t_in, c * t_in,
                      'down' if k == num_blocks - 1 else None) for k in range(num_blocks)]))
            prev = c

        self.predictor = nn.ModuleList()
        switch = num_predictor_blocks // 2  # index of the T_in -> T_out block
        for c in self.mid_channels:
            widths = [c * t_in] * (switch + 1) + [c * t_out] * (num_predictor_blocks - switch)
            self.predictor.append(nn.Sequential(
                *[block(widths[k], widths[k + 1]) for k in range(num_predictor_blocks)]))

        self.decoder = nn.ModuleList()
        dec_out = list(reversed(self.mid_channels[:-1])) + [out_channels]
        prev = self.mid_channels[-1]
        for level_c, c in zip(reversed(self.mid_channels), dec_out):
            cin = (prev + level_c) * t_out
            self.decoder.append(nn.Sequential(
                block(cin, c * t_out, 'up'),
                *[block(c * t_out, c * t_out) for _ in range(num_blocks - 1)]))
            prev = c

    def _run(self, stage: nn.Sequential, x: Tensor) -> Tensor:
        """A stage's blocks, each checkpointed with ``with_cp`` in training."""
        if not use_checkpoint(self, self.with_cp):
            return stage(x)
        for block in stage:
            x = checkpoint_module(block, x)
        return x

    def _fit(self, x: Tensor, size: Sequence[int]) -> Tensor:
        if self.skip_resize == 'crop' or tuple(x.shape[-2:]) == tuple(size):
            return _match_size(x, size)
        return nn.functional.interpolate(x, size=tuple(size), mode='bilinear', align_corners=True)

    def forward(self, x: Tensor) -> Tensor:
        """Args:
            x (Tensor): (B, T_in, C, H, W).

        Returns:
            Tensor: (B, T_out, out_channels, H, W).
        """
        b, t, c, h, w = x.shape
        if (t, c) != (self.in_frames, self.in_channels):
            raise ValueError(f'PyramidPredictor: expected (B, {self.in_frames}, '
                             f'{self.in_channels}, H, W), got {tuple(x.shape)}')
        feat = x.reshape(b, t * c, h, w)
        levels = []
        for stage, predict in zip(self.encoder, self.predictor):
            feat = self._run(stage, feat)
            levels.append(self._run(predict, feat))
        out = levels[-1]
        for stage, level in zip(self.decoder, reversed(levels)):
            out = self._run(stage, torch.cat((self._fit(out, level.shape[-2:]), level), dim=1))
        out = self._fit(out, (h, w))
        return out.view(b, self.out_frames, self.out_channels, h, w)
