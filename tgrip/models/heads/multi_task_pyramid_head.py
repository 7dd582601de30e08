"""All pyramid prediction tasks of TGRIP in one module.

Hand-written. The authors run one independent pyramid per task (four, while the
paper speaks of a "dual pyramid"): that is the default here. ``shared_pyramid=True`` runs one
pyramid and gives every task its own ConvNormAct + Conv1x1 output head (saves one pyramid,
20.5 M parameters at the paper config, per extra task).

The head owns its losses: :meth:`loss` stacks each task's target from the data samples
(written by ``GenerateBEVTargets``) and returns ``loss_<task>`` per task.
"""
import copy
from typing import Dict, List, Optional, Sequence

from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS
from ..utils import check_target_keys, stack_target
from .pyramid_task_head import PyramidTaskHead

__all__ = ['MultiTaskPyramidHead']

# task -> the data-sample target its loss reads
TARGET_KEYS = dict(segmentation='gt_segmentation', flow='gt_flow', centerness='gt_centerness',
                   offsets='gt_offset')


@MODELS.register_module()
class MultiTaskPyramidHead(BaseModule):
    """Per-task (or shared) pyramid predictors with per-task output heads.

    Args:
        tasks (dict[str, int]): task name -> output channels, in output order. Default
            ``dict(segmentation=2, flow=2, centerness=1)``; add ``offsets=2`` for the authors'
            fourth head.
        pyramid (dict): predictor config, copied per task (or built once if shared).
        shared_pyramid (bool): one pyramid for all tasks. Default False (authors).
        sigmoid_tasks (Sequence[str]): tasks whose output goes through a sigmoid (names not in
            ``tasks`` are ignored). Default ``('centerness',)``.
        norm_cfg (dict), act_cfg (dict): of every task's 3x3 ConvNormAct.
        with_cp (bool, optional): activation checkpointing of the pyramids' blocks in training
            (sets ``pyramid.with_cp``; None leaves the pyramid config's own value).
        losses (dict, optional): task name -> loss config (of ``segmentation``, ``flow``,
            ``centerness``, ``offsets``). Entries for tasks not in ``tasks`` are dropped (one
            dict serves heads with and without offsets); every task must have one (no untrained
            output). None: an inference-only head (e.g. an exported model).
    """

    def __init__(self,
                 tasks: Dict[str, int] = dict(segmentation=2, flow=2, centerness=1),
                 pyramid: dict = dict(type='PyramidPredictor'),
                 shared_pyramid: bool = False,
                 sigmoid_tasks: Sequence[str] = ('centerness', ),
                 norm_cfg: dict = dict(type='IN'),
                 act_cfg: dict = dict(type='ReLU'),
                 losses: Optional[Dict[str, dict]] = None,
                 with_cp: Optional[bool] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if not tasks:
            raise ValueError('MultiTaskPyramidHead: no tasks given')
        self.tasks = dict(tasks)
        self.shared_pyramid = shared_pyramid
        pyramid = copy.deepcopy(dict(pyramid))
        if with_cp is not None:  # the head's switch sets every pyramid's
            pyramid['with_cp'] = bool(with_cp)
        self.pyramid = MODELS.build(copy.deepcopy(pyramid)) if shared_pyramid else None
        feat_channels = self.pyramid.out_channels if shared_pyramid else 0
        self.task_heads = nn.ModuleDict({
            name: PyramidTaskHead(
                channels, pyramid=None if shared_pyramid else pyramid,
                feat_channels=feat_channels, sigmoid=name in sigmoid_tasks, norm_cfg=norm_cfg,
                act_cfg=act_cfg)
            for name, channels in self.tasks.items()})
        self.losses = nn.ModuleDict()
        for name, loss_cfg in (losses or {}).items():
            if loss_cfg is None:
                continue
            if name not in TARGET_KEYS:
                raise KeyError(f'MultiTaskPyramidHead: unknown loss {name!r}; known: '
                               f'{list(TARGET_KEYS)}')
            if name in self.tasks:
                self.losses[name] = MODELS.build(copy.deepcopy(dict(loss_cfg)))
        missing = [n for n in self.tasks if n not in self.losses]
        if losses is not None and missing:
            raise ValueError(f'MultiTaskPyramidHead: outputs {missing} have no loss in '
                             'head.losses; their heads would never be trained')

    @property
    def loss_names(self) -> List[str]:
        """Names of the losses :meth:`loss` returns (as ``loss_<name>``)."""
        return list(self.losses)

    def forward(self, x: Tensor) -> Dict[str, Tensor]:
        """Args:
            x (Tensor): (B, T_in, C, H, W) BEV features F_BEV.

        Returns:
            dict[str, Tensor]: task name -> (B, T_out, tasks[name], H, W).
        """
        feats = x if self.pyramid is None else self.pyramid(x)
        return {name: head(feats) for name, head in self.task_heads.items()}

    def loss(self, x: Tensor, data_samples: Sequence) -> Dict[str, Tensor]:
        """Per-task losses against the data samples' targets.

        Args:
            x (Tensor): (B, T_in, C, H, W) BEV features F_BEV.
            data_samples (Sequence[BEVDataSample]): B samples with ``gt_segmentation``
                (T_out, H, W), ``gt_flow`` (T_out, 2, H, W), ``gt_centerness`` (T_out, H, W)
                and, with the offsets task, ``gt_offset`` (T_out, 2, H, W).

        Returns:
            dict[str, Tensor]: ``loss_<task>`` scalars (unweighted).
        """
        if not self.losses:
            raise RuntimeError('MultiTaskPyramidHead: no losses (head.losses is None: an '
                               'inference-only model, e.g. an exported one, cannot compute '
                               'losses)')
        check_target_keys(data_samples, [TARGET_KEYS[n] for n in self.losses],
                          type(self).__name__, 'Is GenerateBEVTargets in the train pipeline?')
        outputs = self(x)
        losses = {}
        for name, loss_fn in self.losses.items():
            pred = outputs[name]
            target = stack_target(data_samples, TARGET_KEYS[name], pred.device)
            if target.shape[:2] != pred.shape[:2] or target.shape[-2:] != pred.shape[-2:]:
                raise ValueError(f'MultiTaskPyramidHead: {TARGET_KEYS[name]} '
                                 f'{tuple(target.shape)} does not match the {name!r} output '
                                 f'{tuple(pred.shape)} (T_out and the BEV grid of model and '
                                 'dataset must agree)')
            losses[f'loss_{name}'] = loss_fn(pred, target)
        return losses
