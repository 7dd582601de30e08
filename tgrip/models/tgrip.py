"""TGRIP: camera-only BEV instance prediction with an auxiliary semantic (teacher) head.

Data flow (DESIGN.md §4; shapes for B windows of T_in input frames, N cameras):

    imgs (B, T_in, N, 3, H_img, W_img) --backbone--> strides 8/16 --neck--> (B·T_in·N, C, H_f,
    W_f)
    --reshape--> (B, T_in, N, C, H_f, W_f) --bev_encoder (cam2img, cam2ego, ego2present,
    bev_aug)--> (B, T_in, C, H, W) --temporal (+ 6-dof ego-motion channels)--> F_BEV
    (B, T_in, C, H, W) --head--> {segmentation (B, T_out, 2, H, W) logits, flow (B, T_out, 2, H, W),
    centerness (B, T_out, 1, H, W) in [0, 1], [offsets (B, T_out, 2, H, W)]}
    F_BEV --semantic_head (training only)--> semantic (B, D, H, W), the present frame.

The BEV grid is one dict (``bev_grid``), the dataset's: the model hands it to the BEV encoder and
derives the temporal module's ``bev_size`` from it, so no grid size is typed in a model config.
The semantic head is dropped at inference (``predict`` never runs it); ``semantic_head=None`` is
the baseline. ``tools/export.py`` writes a checkpoint without it and without the training-only
parts.
"""
import copy
from typing import Dict, List, Optional, Sequence, Tuple, Union

import torch
from mmengine.logging import print_log
from mmengine.model import BaseModel
from torch import Tensor, nn

from tgrip.geometry.bev_grid import bev_grid_size
from tgrip.registry import MODELS
from tgrip.structures import BEVDataSample
from .utils import ego_motion_vectors

__all__ = ['TGRIP', 'TRAINING_ONLY_PREFIXES']

# network output -> the data-sample target(s) its loss reads
TARGET_KEYS = dict(segmentation=('gt_segmentation', ), flow=('gt_flow', ),
                   centerness=('gt_centerness', ), offsets=('gt_offset', ),
                   semantic=('gt_semantic_index', 'gt_semantic_table'))  # + optional ignore
# state-dict prefixes of the parts an inference model does not need (tools/export.py drops them)
TRAINING_ONLY_PREFIXES = ('semantic_head.', 'losses.', 'loss_weighting.')
# network output -> data-sample prediction field written by ``predict``
PRED_KEYS = dict(flow='pred_flow', centerness='pred_centerness', offsets='pred_offset')


def _grid_key(grid: dict) -> tuple:
    """Comparable form of a grid dict (tuples and lists, ints and floats alike)."""
    return tuple((k, tuple(float(v) for v in grid[k])) for k in sorted(grid))


def _cfg(cfg: Union[dict, None]) -> Optional[dict]:
    """Plain deep copy of a (Config)dict so building never mutates the caller's config."""
    return None if cfg is None else copy.deepcopy(dict(cfg))


@MODELS.register_module()
class TGRIP(BaseModel):
    """The TGRIP predictor (``loss`` / ``predict`` / ``_forward``).

    Args:
        backbone (dict): image backbone, (B·T_in·N, 3, H, W) -> list of maps
            (e.g. ``TimmBackbone``).
        neck (dict): list of maps -> one map (B·T_in·N, C, H_f, W_f) or a list of such maps.
        bev_encoder (dict): camera -> BEV encoder (``BEVFormerEncoder``); its ``bev_grid`` is
            filled in from ``bev_grid``.
        temporal (dict): (B, T_in, C, H, W) -> (B, T_in, C', H, W) (``PredFormerTemporal``); its
            ``bev_size`` is derived from ``bev_grid``; it receives (B, T_in, E) ego-motion vectors
            when its ``ego_channels`` > 0.
        head (dict): F_BEV -> dict of task outputs (``MultiTaskPyramidHead``).
        bev_neck (dict, optional): per-frame BEV refinement (B, T_in, C, H, W) -> same shape
            between the encoder and the temporal module (``BEVResUNet``, the authors' SparseUNet
            stage; ``configs/official/``). None = none (the default model).
        bev_grid (dict): ``dict(xbound=..., ybound=..., zbound=...)``, the dataset's grid (a
            top-level config sets ``model = dict(bev_grid=_base_.bev_grid)``).
        semantic_head (dict, optional): auxiliary head F_BEV -> (B, D, H, W). Its ``embed_dim``
            must be given (from the teacher config). None = the baseline.
        losses (dict): output name -> loss config, for ``segmentation``, ``flow``, ``centerness``
            and (when produced) ``offsets`` / ``semantic``. Entries for outputs this model does
            not produce are dropped (so one loss dict serves the baseline and TGRIP); every
            produced output must have one (no untrained head).
        loss_weighting (dict, optional): combines the per-task losses (``UncertaintyWeighting``);
            built with the active loss ``names``. None = plain sum (e.g. an inference-only model).
        postprocess (dict, optional): keyword arguments of
            :func:`tgrip.evaluation.postprocess.predict_instances` (``conf_threshold``,
            ``nms_kernel``, ...).
        test_cfg (dict, optional): inference overrides; its ``postprocess`` entries update
            ``postprocess`` (e.g. a conf-threshold sweep from the command line).
        data_preprocessor (dict, optional): default ``BEVDataPreprocessor`` (ImageNet RGB).
        init_cfg (dict, optional): mmengine init config.
    """

    def __init__(self,
                 backbone: dict,
                 neck: dict,
                 bev_encoder: dict,
                 temporal: dict,
                 head: dict,
                 bev_neck: Optional[dict] = None,
                 bev_grid: Optional[dict] = None,
                 semantic_head: Optional[dict] = None,
                 losses: Optional[Dict[str, dict]] = None,
                 loss_weighting: Optional[dict] = None,
                 postprocess: Optional[dict] = None,
                 test_cfg: Optional[dict] = None,
                 data_preprocessor: Optional[Union[dict, nn.Module]] = None,
                 init_cfg: Optional[dict] = None) -> None:
        if data_preprocessor is None:
            data_preprocessor = dict(type='BEVDataPreprocessor')
        if isinstance(data_preprocessor, dict):
            # our registry, not mmengine's root: works without a default scope
            data_preprocessor = MODELS.build(_cfg(data_preprocessor))
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)

        bev_encoder = _cfg(bev_encoder)
        if bev_grid is None:
            bev_grid = bev_encoder.get('bev_grid')
        if bev_grid is None:
            raise ValueError('TGRIP: model.bev_grid is not set. Use the dataset\'s grid, e.g. '
                             'model = dict(bev_grid=_base_.bev_grid) in the top-level config.')
        bev_grid = _cfg(bev_grid)
        if bev_encoder.get('bev_grid') is not None and \
                _grid_key(bev_encoder['bev_grid']) != _grid_key(bev_grid):
            raise ValueError(f'TGRIP: bev_encoder.bev_grid {bev_encoder["bev_grid"]} differs '
                             f'from model.bev_grid {bev_grid}; set only model.bev_grid')
        bev_encoder['bev_grid'] = bev_grid
        self.bev_grid = bev_grid
        self.bev_size: Tuple[int, int] = tuple(bev_grid_size(bev_grid))

        temporal = _cfg(temporal)
        if temporal.get('bev_size') is not None and tuple(temporal['bev_size']) != self.bev_size:
            raise ValueError(f'TGRIP: temporal.bev_size {tuple(temporal["bev_size"])} does not '
                             f'match the grid {self.bev_size}; leave it unset')
        temporal['bev_size'] = self.bev_size

        self.backbone = MODELS.build(_cfg(backbone))
        self.neck = MODELS.build(_cfg(neck))
        self.bev_encoder = MODELS.build(bev_encoder)
        self.bev_neck = None if bev_neck is None else MODELS.build(_cfg(bev_neck))
        self.temporal = MODELS.build(temporal)
        self.head = MODELS.build(_cfg(head))
        self.semantic_head = None
        if semantic_head is not None:
            semantic_head = _cfg(semantic_head)
            if semantic_head.get('embed_dim') is None:
                raise ValueError('TGRIP: semantic_head.embed_dim is not set; take it from the '
                                 'teacher config, e.g. embed_dim=semantic_teacher["embed_dim"]')
            self.semantic_head = MODELS.build(semantic_head)

        self.output_names = self._output_names()
        self.losses = nn.ModuleDict()
        for name, loss_cfg in (losses or {}).items():
            if loss_cfg is None:
                continue
            if name not in TARGET_KEYS:
                raise KeyError(f'TGRIP: unknown loss {name!r}; known: {list(TARGET_KEYS)}')
            if name in self.output_names:
                self.losses[name] = MODELS.build(_cfg(loss_cfg))
        if losses is not None:
            missing = [n for n in self.output_names if n not in self.losses]
            if missing:
                raise ValueError(f'TGRIP: outputs {missing} have no loss in model.losses; their '
                                 'heads would never be trained')
        self.loss_weighting = None
        if loss_weighting is not None:
            weighting = _cfg(loss_weighting)
            names = weighting.setdefault('names', list(self.losses))
            if names is None or sorted(names) != sorted(self.losses):
                raise ValueError(f'TGRIP: loss_weighting.names {names} must be the active losses '
                                 f'{list(self.losses)} (leave it unset to have them filled in)')
            self.loss_weighting = MODELS.build(weighting)

        self.postprocess_cfg = _cfg(postprocess) or {}
        self.test_cfg = _cfg(test_cfg) or {}
        self.postprocess_cfg.update(self.test_cfg.get('postprocess', {}))

    def _output_names(self) -> List[str]:
        """Names of the outputs of :meth:`_forward` in training (head tasks, then semantic)."""
        tasks = getattr(self.head, 'tasks', None)
        if tasks is None:
            raise TypeError(f'TGRIP: head {type(self.head).__name__} must expose its task '
                            'names as `.tasks`')
        names = list(tasks)
        for required in ('segmentation', 'flow', 'centerness'):
            if required not in names:
                raise ValueError(f'TGRIP: the head must predict {required!r} (post-processing '
                                 f'needs it), it predicts {names}')
        if self.semantic_head is not None:
            names.append('semantic')
        return names

    # ------------------------------------------------------------------ forward
    # eval: run the backbone frame by frame (set by tgrip.apis.StreamingPredictor)
    img_feats_per_frame = False

    def extract_img_feats(self, imgs: Tensor) -> List[Tensor]:
        """Backbone + neck of every image; independent of the poses (streaming keeps them).

        Args:
            imgs (Tensor): (B, T, N, 3, H, W) normalised images (any T).

        Returns:
            list[Tensor]: per feature level (B, T, N, C, H_f, W_f).
        """
        if imgs.dim() != 6:
            raise ValueError(f'TGRIP: imgs must be (B, T_in, N, 3, H, W), got {tuple(imgs.shape)}')
        b, t, n = imgs.shape[:3]
        if self.img_feats_per_frame and not self.training and t > 1:
            # at inference one frame at a time (B·N images per call): a frame's features then do
            # not depend on the batch composition, so the streaming predictor, which computes
            # each frame once, reproduces this forward bit for bit (training keeps one call:
            # batch-norm statistics over all B·T·N images)
            per_frame = [self.extract_img_feats(imgs[:, i:i + 1]) for i in range(t)]
            return [torch.cat(level, 1) for level in zip(*per_frame)]
        feats = self.neck(self.backbone(imgs.flatten(0, 2)))
        levels = [feats] if isinstance(feats, Tensor) else list(feats)
        return [f.view(b, t, n, *f.shape[1:]) for f in levels]

    def encode_bev(self, levels: List[Tensor], inputs: Dict[str, Tensor],
                   img_shape: Tuple[int, int]) -> Tensor:
        """Image features (see :meth:`extract_img_feats`) -> (B, T_in, C, H, W) BEV features in
        the present grid given by ``inputs`` (``cam2img``, ``cam2ego``, ``ego2present``,
        optional ``bev_aug``; see :meth:`extract_bev`)."""
        return self.bev_encoder(levels[0] if len(levels) == 1 else levels, inputs['cam2img'],
                                inputs['cam2ego'], inputs['ego2present'], inputs.get('bev_aug'),
                                tuple(img_shape))

    def extract_bev(self, inputs: Dict[str, Tensor]) -> Tensor:
        """Images -> per-frame BEV features in the present augmented grid.

        Args:
            inputs (dict): ``imgs`` (B, T_in, N, 3, H, W) normalised, ``cam2img``
                (B, T_in, N, 3, 3), ``cam2ego`` (B, T_in, N, 4, 4), ``ego2present``
                (B, T_in, 4, 4), optional ``bev_aug`` (B, 4, 4).

        Returns:
            Tensor: (B, T_in, C, H, W).
        """
        imgs = inputs['imgs']
        return self.encode_bev(self.extract_img_feats(imgs), inputs, imgs.shape[-2:])

    def _forward(self,
                 inputs: Dict[str, Tensor],
                 data_samples: Optional[List[BEVDataSample]] = None,
                 with_semantic: Optional[bool] = None) -> Dict[str, Tensor]:
        """Network outputs (mode ``'tensor'``).

        Args:
            inputs (dict): the preprocessed batch (see :meth:`extract_bev`) plus
                ``ego_prev2cur`` (B, T_in, 4, 4) for the ego-motion channels.
            data_samples: unused.
            with_semantic (bool, optional): run the semantic head; default: when it exists and
                the model is in training mode.

        Returns:
            dict[str, Tensor]: ``segmentation`` (B, T_out, 2, H, W) logits, ``flow``
            (B, T_out, 2, H, W) in cells (Δcol, Δrow), ``centerness`` (B, T_out, 1, H, W) in
            [0, 1] (sigmoid already applied), ``offsets`` (B, T_out, 2, H, W) if the head has
            them, and ``semantic`` (B, D, H, W) (present frame) when the semantic head runs.
        """
        bev = self.extract_bev(inputs)
        if self.bev_neck is not None:
            bev = self.bev_neck(bev)
        ego = None
        if getattr(self.temporal, 'ego_channels', 0):
            ego = ego_motion_vectors(inputs['ego_prev2cur']).to(bev.dtype)
        feats = self.temporal(bev, ego)
        outputs = dict(self.head(feats))
        if with_semantic is None:
            with_semantic = self.training
        if with_semantic and self.semantic_head is not None:
            outputs['semantic'] = self.semantic_head(feats)
        return outputs

    def forward(self,
                inputs: Dict[str, Tensor],
                data_samples: Optional[List[BEVDataSample]] = None,
                mode: str = 'tensor') -> Union[Dict[str, Tensor], List[BEVDataSample]]:
        """``'loss'`` -> dict of losses, ``'predict'`` -> data samples, ``'tensor'`` -> outputs."""
        if mode == 'loss':
            return self.loss(inputs, data_samples)
        if mode == 'predict':
            return self.predict(inputs, data_samples)
        if mode == 'tensor':
            return self._forward(inputs, data_samples)
        raise ValueError(f'TGRIP: invalid mode {mode!r}; use "loss", "predict" or "tensor"')

    # ------------------------------------------------------------------ loss
    def _stack_targets(self, data_samples: Sequence[BEVDataSample], name: str,
                       like: Tensor) -> Union[Tensor, Tuple[Tensor, Tensor, Optional[Tensor]]]:
        keys = TARGET_KEYS[name]
        absent = [k for k in keys if any(k not in s for s in data_samples)]
        if absent:
            hint = (' Add the semantic-GT transform (LoadSemanticTargets) to the train pipeline, '
                    'or set model.semantic_head=None for the baseline.') if name == 'semantic' \
                else ' Is GenerateBEVTargets in the train pipeline?'
            raise KeyError(f'TGRIP: the {name!r} loss needs {list(keys)} in every data sample; '
                           f'missing {absent}.{hint}')
        device = like.device
        if name == 'semantic':
            index = torch.stack([torch.as_tensor(s.gt_semantic_index) for s in data_samples])
            tables = [torch.as_tensor(s.gt_semantic_table) for s in data_samples]
            dims = {tuple(t.shape[1:]) for t in tables}
            if len(dims) != 1 or tables[0].dim() != 2 or tables[0].shape[1] != like.shape[1]:
                shapes = [tuple(t.shape) for t in tables]
                raise ValueError(f'TGRIP: gt_semantic_table shapes {shapes} do not match the '
                                 f'semantic head width {like.shape[1]}: the semantic cache and '
                                 'semantic_head.embed_dim must come from the same teacher')
            # tables of different K are zero-padded to one (B, K_max+1, D) tensor; padded rows
            # are never indexed (and zero rows are excluded by the loss anyway)
            rows = max(t.shape[0] for t in tables)
            table = like.new_zeros((len(tables), rows, like.shape[1]))
            for i, t in enumerate(tables):
                table[i, :t.shape[0]] = t.to(device=device, dtype=like.dtype)
            # optional (H, W) mask of vehicle cells without an embedding (LoadSemanticTargets,
            # missing='ignore'): left out of the loss; all samples or none carry it
            ignore = None
            if all('gt_semantic_ignore' in s for s in data_samples):
                ignore = torch.stack([torch.as_tensor(s.gt_semantic_ignore)
                                      for s in data_samples]).to(device=device, dtype=torch.bool)
            return index.to(device=device, dtype=torch.long), table, ignore
        target = torch.stack([torch.as_tensor(s.get(keys[0])) for s in data_samples]).to(device)
        if target.shape[:2] != like.shape[:2] or target.shape[-2:] != like.shape[-2:]:
            raise ValueError(f'TGRIP: {keys[0]} {tuple(target.shape)} does not match the '
                             f'{name!r} output {tuple(like.shape)} (T_out and the BEV grid of '
                             'model and dataset must agree)')
        return target

    def loss(self, inputs: Dict[str, Tensor],
             data_samples: List[BEVDataSample]) -> Dict[str, Tensor]:
        """Per-task losses, combined by ``loss_weighting``.

        Returns:
            dict[str, Tensor]: the terms to optimise (keys contain ``'loss'``, so
            ``parse_losses`` sums them) plus unweighted per-task values for logging.
        """
        if not self.losses:
            raise RuntimeError('TGRIP: model.losses is empty (an inference-only model, e.g. an '
                               'exported one, cannot compute losses)')
        if not data_samples:
            raise ValueError('TGRIP.loss needs the data samples with the targets')
        outputs = self._forward(inputs, data_samples,
                                with_semantic=self.semantic_head is not None)
        raw = {}
        for name, loss_fn in self.losses.items():
            pred = outputs[name]
            target = self._stack_targets(data_samples, name, pred)
            if name == 'semantic':
                raw[name] = loss_fn(pred, *target)
            else:
                raw[name] = loss_fn(pred, target)
        if self.loss_weighting is None:
            return {f'loss_{name}': value for name, value in raw.items()}
        return self.loss_weighting(raw)

    # ------------------------------------------------------------------ predict
    @torch.no_grad()
    def predict(self, inputs: Dict[str, Tensor],
                data_samples: Optional[List[BEVDataSample]] = None) -> List[BEVDataSample]:
        """Instance prediction; the semantic head is never run.

        Fills every data sample with ``pred_segmentation`` (T_out, H, W) long (argmax),
        ``pred_instance`` (T_out, H, W) long ids (0 = background), ``pred_flow``
        (T_out, 2, H, W), ``pred_centerness`` (T_out, H, W) and, if predicted, ``pred_offset``
        (T_out, 2, H, W).
        """
        # imported here: tgrip.evaluation (metrics) is not needed to build or train the model
        from tgrip.evaluation.postprocess import predict_instances

        outputs = self._forward(inputs, data_samples, with_semantic=False)
        instances = predict_instances(outputs['segmentation'], outputs['flow'],
                                      outputs['centerness'], **self.postprocess_cfg)
        segmentation = outputs['segmentation'].argmax(2)
        bs = segmentation.shape[0]
        if data_samples is None:
            data_samples = [BEVDataSample() for _ in range(bs)]
        if len(data_samples) != bs:
            raise ValueError(f'TGRIP.predict: {len(data_samples)} data samples for a batch of '
                             f'{bs}')
        for i, sample in enumerate(data_samples):
            sample.pred_segmentation = segmentation[i]
            sample.pred_instance = instances[i].long()
            for name, field in PRED_KEYS.items():
                if name in outputs:
                    value = outputs[name][i]
                    sample.set_field(value[:, 0] if name == 'centerness' else value, field)
        return data_samples

    # ------------------------------------------------------------------ deployment
    def deploy_state_dict(self) -> Dict[str, Tensor]:
        """The state dict without training-only parts (semantic head, losses, loss weights)."""
        return {k: v for k, v in self.state_dict().items()
                if not k.startswith(TRAINING_ONLY_PREFIXES)}

    def log_num_params(self) -> Dict[str, int]:
        """Parameter count per top-level module (logged; returned for tests and benchmarks)."""
        counts = {name: sum(p.numel() for p in module.parameters())
                  for name, module in self.named_children()}
        counts['total'] = sum(p.numel() for p in self.parameters())
        print_log('TGRIP parameters: ' + ', '.join(f'{k} {v:,}' for k, v in counts.items()),
                  logger='current')
        return counts
