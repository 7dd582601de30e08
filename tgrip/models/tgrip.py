"""TGRIP: camera-only BEV instance prediction with an auxiliary semantic (teacher) head.

Data flow (shapes for B windows of T_in input frames, N cameras):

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
from .utils import check_test_cfg, ego_motion_vectors, predict_instances

__all__ = ['TGRIP', 'TRAINING_ONLY_PREFIXES', 'LOSS_TERMS_ATTR']

# attribute of the summed loss that carries the logged terms (the optimizer wrapper's
# non-finite check names the terms that went NaN / inf)
LOSS_TERMS_ATTR = 'loss_terms'

# state-dict prefixes of the parts an inference model does not need (tools/export.py drops them;
# the loss modules hold no state)
TRAINING_ONLY_PREFIXES = ('semantic_head.', 'loss_weighting.')
# network output -> data-sample prediction field written by ``predict``
PRED_KEYS = dict(flow='pred_flow', centerness='pred_centerness', offsets='pred_offset')
# outputs the post-processing needs
REQUIRED_TASKS = ('segmentation', 'flow', 'centerness')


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
        bev_encoder (dict): camera -> BEV encoder (``BEVFormerEncoder``); built with
            ``bev_grid`` (do not set its own).
        temporal (dict): (B, T_in, C, H, W) -> (B, T_in, C', H, W) (``PredFormerTemporal``);
            built with ``bev_size`` = the grid's (H, W) (do not set its own); it receives
            (B, T_in, E) ego-motion vectors when its ``ego_channels`` > 0.
        head (dict): F_BEV -> dict of task outputs, with its losses (``MultiTaskPyramidHead``);
            must predict ``segmentation``, ``flow`` and ``centerness``.
        bev_neck (dict, optional): per-frame BEV refinement (B, T_in, C, H, W) -> same shape
            between the encoder and the temporal module (``BEVResUNet``, the authors' SparseUNet
            stage; ``configs/official/``). None = none (the default model).
        bev_grid (dict): ``dict(xbound=..., ybound=...)``, the dataset's grid (a top-level
            config's ``bev_grid``, late-bound by the tools: tgrip/utils/grid_refs.py).
        semantic_head (dict, optional): auxiliary head F_BEV -> (B, D, H, W) with its loss
            (``SemanticHead``). None = the baseline.
        loss_weighting (dict, optional): combines the heads' losses (``UncertaintyWeighting``);
            built with the heads' loss ``names``. None = plain sum (e.g. an inference-only model).
        postprocess (dict, optional): keyword arguments of
            :func:`tgrip.models.utils.predict_instances` (``conf_threshold``,
            ``nms_kernel``, ...). ``nms_kernel=None`` (no range gave one) derives the window
            from the grid's half-extent, ``round(350 / extent)``.
        test_cfg (dict, optional): inference switches (unknown keys are refused; the
            post-processing is ``postprocess`` alone): ``semantic=True`` makes ``predict`` also
            run the semantic head (``pred_semantic``, for the semantic metric and the query
            tool; off by default: the head is training-only); ``semantic='auto'`` runs it for
            the batches whose data samples carry teacher targets (``gt_semantic_index``, from
            ``LoadSemanticTargets``), so a test pipeline with targets gets the semantic metric
            and validation without them does not pay for the head. The CPU rewrites are
            :func:`tgrip.apis.optimize_for_inference` on the loaded model (their former keys
            are refused when True, dropped when False).
        img_feats_per_frame (bool): in eval mode the backbone runs one frame at a time, so the
            forward equals the streaming predictor's bit for bit. Default False.
        history_no_grad (bool): in training, the past frames run through backbone, neck and BEV
            encoder under ``torch.no_grad()`` (BEVFormer's history BEV), so only the present
            frame trains the trunk; a demo step costs about 0.77x (docs/benchmarks.md). Two
            backbone calls a step, each with its own batch-norm statistics. Sets the encoder's
            ``history_no_grad``; eval mode is unchanged. Default False.
        frozen_modules (sequence of str): children kept fixed in training (e.g. ``('backbone',
            'neck', 'bev_encoder')``): no gradients (``requires_grad=False``, so autograd does
            not record their forward and skips their backward) and always in eval mode
            (batch-norm statistics and dropout as at inference). Default: none.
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
                 loss_weighting: Optional[dict] = None,
                 postprocess: Optional[dict] = None,
                 test_cfg: Optional[dict] = None,
                 img_feats_per_frame: bool = False,
                 history_no_grad: bool = False,
                 frozen_modules: Sequence[str] = (),
                 data_preprocessor: Optional[Union[dict, nn.Module]] = None,
                 init_cfg: Optional[dict] = None) -> None:
        if data_preprocessor is None:
            data_preprocessor = dict(type='BEVDataPreprocessor')
        if isinstance(data_preprocessor, dict):
            # our registry, not mmengine's root: works without a default scope
            data_preprocessor = MODELS.build(_cfg(data_preprocessor))
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        if bev_grid is None:
            raise ValueError('TGRIP: model.bev_grid is not set. Use the dataset\'s grid, e.g. '
                             'a range in _base_ (configs/_base_/ranges/) and read the config with '
                             'tgrip.utils.load_config / resolve_config_refs.')
        self.bev_grid = _cfg(bev_grid)
        self.img_feats_per_frame = bool(img_feats_per_frame)
        self.bev_size: Tuple[int, int] = tuple(bev_grid_size(self.bev_grid))
        # the grid's one way into the encoder and the temporal module
        bev_encoder, temporal = _cfg(bev_encoder), _cfg(temporal)
        for name, part, key in (('bev_encoder', bev_encoder, 'bev_grid'),
                                ('temporal', temporal, 'bev_size')):
            if part.get(key) is not None:
                raise ValueError(f'TGRIP: {name}.{key} is set; it comes from model.bev_grid '
                                 f'({self.bev_size[0]} x {self.bev_size[1]} cells): leave it '
                                 'unset')

        self.history_no_grad = bool(history_no_grad)
        if self.history_no_grad:
            if bev_encoder.get('history_no_grad') is False:
                raise ValueError('TGRIP: history_no_grad=True but bev_encoder.history_no_grad='
                                 'False; leave the encoder\'s unset (the detector sets it)')
            bev_encoder = dict(bev_encoder, history_no_grad=True)

        self.backbone = MODELS.build(_cfg(backbone))
        self.neck = MODELS.build(_cfg(neck))
        self.bev_encoder = MODELS.build(dict(bev_encoder, bev_grid=self.bev_grid))
        self.bev_neck = None if bev_neck is None else MODELS.build(_cfg(bev_neck))
        self.temporal = MODELS.build(dict(temporal, bev_size=self.bev_size))
        self.head = MODELS.build(_cfg(head))
        missing = [t for t in REQUIRED_TASKS if t not in getattr(self.head, 'tasks', ())]
        if missing:
            raise ValueError(f'TGRIP: the head must predict {missing} (post-processing needs them)')
        self.semantic_head = None if semantic_head is None else MODELS.build(_cfg(semantic_head))

        self.loss_weighting = None
        if loss_weighting is not None:
            if loss_weighting.get('names') is not None:
                raise ValueError('TGRIP: loss_weighting.names is set; it comes from the heads\' '
                                 'losses: leave it unset')
            names = [*self.head.loss_names,
                     *(self.semantic_head.loss_names if self.semantic_head else [])]
            self.loss_weighting = MODELS.build(dict(_cfg(loss_weighting), names=names))

        self.postprocess_cfg = _cfg(postprocess) or {}
        self.test_cfg = check_test_cfg(_cfg(test_cfg) or {})
        if self.postprocess_cfg.get('nms_kernel', 0) is None:
            self.postprocess_cfg.setdefault('spatial_extent',
                                            float(max(abs(v) for v in self.bev_grid['xbound'][:2])))
        self.frozen_modules = self._check_frozen(frozen_modules)
        for name in self.frozen_modules:
            getattr(self, name).requires_grad_(False)

    def _check_frozen(self, names: Sequence[str]) -> Tuple[str, ...]:
        if isinstance(names, str):
            names = (names, )
        parts = [n for n, m in self.named_children() if n != 'data_preprocessor']
        unknown = [n for n in names if n not in parts]
        if unknown:
            raise ValueError(f'TGRIP: model.frozen_modules names {unknown}, which are not parts '
                             f'of this model; parts: {parts}')
        return tuple(names)

    def train(self, mode: bool = True) -> 'TGRIP':
        """As ``nn.Module.train``; the ``frozen_modules`` stay in eval mode."""
        super().train(mode)
        for name in self.frozen_modules:
            getattr(self, name).eval()
        return self

    # ------------------------------------------------------------------ forward
    # eval: a runtime backend that computes _forward's outputs from exported graphs (set by
    # tgrip.apis.attach_runtime_backend; None = this PyTorch module)
    runtime_backend = None

    def extract_img_feats(self, imgs: Tensor, per_frame: Optional[bool] = None) -> List[Tensor]:
        """Backbone + neck of every image; independent of the poses (streaming keeps them).

        Args:
            imgs (Tensor): (B, T, N, 3, H, W) normalised images (any T).
            per_frame (bool, optional): one backbone call per frame (B·N images; what the
                streaming predictor asks for); default ``img_feats_per_frame`` in eval mode.

        Returns:
            list[Tensor]: per feature level (B, T, N, C, H_f, W_f).
        """
        if imgs.dim() != 6:
            raise ValueError(f'TGRIP: imgs must be (B, T_in, N, 3, H, W), got {tuple(imgs.shape)}')
        t = imgs.shape[1]
        if per_frame is None:
            per_frame = self.img_feats_per_frame and not self.training
        if per_frame and t > 1:
            frames = [self._backbone_neck(imgs[:, i:i + 1]) for i in range(t)]
            return [torch.cat(level, 1) for level in zip(*frames)]
        if self.history_no_grad and self.training and t > 1:
            # past frames without a graph: one backbone call for them, one for the present
            with torch.no_grad():
                past = self._backbone_neck(imgs[:, :-1])
            return [torch.cat(level, 1) for level in zip(past, self._backbone_neck(imgs[:, -1:]))]
        return self._backbone_neck(imgs)

    def _backbone_neck(self, imgs: Tensor) -> List[Tensor]:
        """(B, T, N, 3, H, W) -> per level (B, T, N, C, H_f, W_f), all images in one call."""
        b, t, n = imgs.shape[:3]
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

    def extract_feat(self, inputs: Dict[str, Tensor]) -> Tensor:
        """Images -> F_BEV (B, T_in, C', H, W): BEV encoder, the optional BEV neck, then the
        temporal module.

        Args:
            inputs (dict): the preprocessed batch (see :meth:`extract_bev`) plus
                ``ego_prev2cur`` (B, T_in, 4, 4) for the ego-motion channels.
        """
        bev = self.extract_bev(inputs)
        if self.bev_neck is not None:
            bev = self.bev_neck(bev)
        ego = None
        if getattr(self.temporal, 'ego_channels', 0):
            ego = ego_motion_vectors(inputs['ego_prev2cur']).to(bev.dtype)
        return self.temporal(bev, ego)

    def _forward(self,
                 inputs: Dict[str, Tensor],
                 data_samples: Optional[List[BEVDataSample]] = None,
                 with_semantic: Optional[bool] = None) -> Dict[str, Tensor]:
        """Network outputs (mode ``'tensor'``).

        Args:
            inputs (dict): the preprocessed batch (see :meth:`extract_feat`).
            data_samples: unused.
            with_semantic (bool, optional): run the semantic head; default: when it exists and
                the model is in training mode.

        Returns:
            dict[str, Tensor]: ``segmentation`` (B, T_out, 2, H, W) logits, ``flow``
            (B, T_out, 2, H, W) in cells (Δcol, Δrow), ``centerness`` (B, T_out, 1, H, W) in
            [0, 1] (sigmoid already applied), ``offsets`` (B, T_out, 2, H, W) if the head has
            them, and ``semantic`` (B, D, H, W) (present frame) when the semantic head runs.
        """
        if self.runtime_backend is not None and not self.training:
            # the exported graphs compute the outputs (tgrip.apis.attach_runtime_backend)
            if with_semantic:
                raise ValueError('TGRIP: the exported graphs of the runtime backend have no '
                                 'semantic head; set test_cfg.semantic=False')
            return dict(self.runtime_backend(inputs))
        feats = self.extract_feat(inputs)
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
    def loss(self, inputs: Dict[str, Tensor],
             data_samples: List[BEVDataSample]) -> Dict[str, Tensor]:
        """The heads' losses, combined by ``loss_weighting``.

        Returns:
            dict[str, Tensor]: the terms to optimise (keys contain ``'loss'``, so
            ``parse_losses`` sums them) plus unweighted per-task values for logging.
        """
        feats = self.extract_feat(inputs)
        losses = self.head.loss(feats, data_samples)
        if self.semantic_head is not None:
            losses.update(self.semantic_head.loss(feats, data_samples))
        if self.loss_weighting is None:
            return losses
        return self.loss_weighting({k[len('loss_'):]: v for k, v in losses.items()})

    def parse_losses(self, losses: Dict[str, Tensor]) -> Tuple[Tensor, Dict[str, Tensor]]:
        """mmengine's sum of the ``loss`` terms; the summed tensor also carries every logged
        term as ``loss.loss_terms`` (:data:`LOSS_TERMS_ATTR`)."""
        loss, log_vars = super().parse_losses(losses)
        setattr(loss, LOSS_TERMS_ATTR, {k: v for k, v in log_vars.items() if k != 'loss'})
        return loss, log_vars

    # ------------------------------------------------------------------ predict
    @torch.no_grad()
    def predict(self, inputs: Dict[str, Tensor],
                data_samples: Optional[List[BEVDataSample]] = None) -> List[BEVDataSample]:
        """Instance prediction; the semantic head runs only as ``test_cfg.semantic`` says.

        Fills every data sample with ``pred_segmentation`` (T_out, H, W) long (argmax),
        ``pred_instance`` (T_out, H, W) long ids (0 = background), ``pred_flow``
        (T_out, 2, H, W), ``pred_centerness`` (T_out, H, W), if predicted, ``pred_offset``
        (T_out, 2, H, W), and with ``test_cfg.semantic`` ``pred_semantic`` (D, H, W), the
        present frame.
        """
        with_semantic = self.test_cfg.get('semantic', False)
        if with_semantic == 'auto':
            # the test pipeline loaded teacher targets (LoadSemanticTargets): a semantic metric
            # will read pred_semantic; a validation pipeline without them skips the head
            with_semantic = (self.semantic_head is not None and bool(data_samples) and all(
                'gt_semantic_index' in sample for sample in data_samples))
        elif not isinstance(with_semantic, bool):
            raise ValueError(f"TGRIP: test_cfg.semantic must be True, False or 'auto', got "
                             f'{with_semantic!r}')
        if with_semantic and self.semantic_head is None:
            raise ValueError('TGRIP: test_cfg.semantic=True but the model has no semantic head')
        outputs = self._forward(inputs, data_samples, with_semantic=with_semantic)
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
            if 'semantic' in outputs:
                sample.pred_semantic = outputs['semantic'][i]
        return data_samples

    # ------------------------------------------------------------------ deployment
    def deploy_state_dict(self) -> Dict[str, Tensor]:
        """The state dict without training-only parts (semantic head, loss weights)."""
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
