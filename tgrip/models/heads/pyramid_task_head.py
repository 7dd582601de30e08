"""One prediction task (segmentation, flow, centerness, offsets) on top of a pyramid predictor.

Hand-written (the authors' design): per output frame, ConvNormAct(feat -> feat, 3x3, no bias,
InstanceNorm, ReLU) and a Conv1x1 to the task's channels, optionally followed by a sigmoid
(centerness: the head returns probabilities in [0, 1], and the loss must not apply one again).
"""
import copy
from typing import Optional

from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.models.predictors import PyramidPredictor  # noqa: F401  (registers it)
from tgrip.registry import MODELS

__all__ = ['PyramidTaskHead']


@MODELS.register_module()
class PyramidTaskHead(BaseModule):
    """Pyramid predictor + per-frame conv head for one task.

    Args:
        out_channels (int): task channels (segmentation 2 logits, flow 2, centerness 1,
            offsets 2).
        pyramid (dict, optional): config of the predictor (e.g. ``dict(type='PyramidPredictor',
            in_channels=128, out_channels=64)``). ``None``: no predictor; the input is already
            pyramid features (B, T_out, feat_channels, H, W) (the shared-pyramid case).
        feat_channels (int): channels per frame of the pyramid output; ignored (taken from the
            built predictor's ``out_channels``) when ``pyramid`` is given. Default 64.
        sigmoid (bool): apply a sigmoid to the output (centerness). Default False.
        norm_cfg (dict), act_cfg (dict): of the 3x3 ConvNormAct (InstanceNorm, ReLU).
    """

    def __init__(self,
                 out_channels: int,
                 pyramid: Optional[dict] = dict(type='PyramidPredictor'),
                 feat_channels: int = 64,
                 sigmoid: bool = False,
                 norm_cfg: dict = dict(type='IN'),
                 act_cfg: dict = dict(type='ReLU'),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.pyramid = None if pyramid is None else MODELS.build(copy.deepcopy(pyramid))
        if self.pyramid is not None:
            feat_channels = self.pyramid.out_channels
        self.out_channels = out_channels
        self.sigmoid = sigmoid
        self.conv = ConvModule(feat_channels, feat_channels, 3, padding=1, norm_cfg=norm_cfg,
                               act_cfg=act_cfg)
        self.out_conv = nn.Conv2d(feat_channels, out_channels, 1)

    def forward(self, x: Tensor) -> Tensor:
        """Args:
            x (Tensor): (B, T_in, C, H, W) BEV features, or (B, T_out, feat_channels, H, W)
                pyramid features when built with ``pyramid=None``.

        Returns:
            Tensor: (B, T_out, out_channels, H, W); logits, or probabilities if ``sigmoid``.
        """
        feats = x if self.pyramid is None else self.pyramid(x)
        b, t = feats.shape[:2]
        out = self.out_conv(self.conv(feats.flatten(0, 1)))
        if self.sigmoid:
            out = out.sigmoid()
        return out.view(b, t, *out.shape[1:])
