"""Frame-by-frame inference that keeps the image features of the past frames.

A deployed predictor sees one new set of N camera images per key frame. Of the full-window
forward (``TGRIP._forward``), only the backbone + neck of each frame is independent of the
present ego pose; the view transform puts *every* input frame into the present frame's BEV grid
(its pillars are moved by ``ego2present``), so it, the temporal module, the heads and the
post-processing are recomputed at every frame. :class:`StreamingPredictor` therefore caches the
image features of the last T_in - 1 frames and runs the rest on the window they form with the
new frame: the result is the full-window forward of the same window. The predictor asks the
model for each frame's features alone (``model.extract_img_feats(imgs, per_frame=True)``); a
model built with ``img_feats_per_frame=True`` computes its own eval forward the same way, and
the two then agree bit for bit, otherwise to float rounding (~1e-5).
"""
import copy
import time
from collections import deque
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
from mmengine.dataset import Compose
from torch import Tensor

from tgrip.geometry import ego_to_present, future_egomotion
from tgrip.models.utils import ego_motion_vectors
# the post-processing entry point (one line, so it can be repointed when it moves)
from tgrip.models.utils import predict_instances
from tgrip.structures import BEVDataSample

from .stream_result import StreamResult

__all__ = ['StreamingPredictor', 'frame_pipeline_cfg', 'forward_from_img_feats']

# pipeline steps that need the future frames or the annotations: not run on a live frame
TARGET_TRANSFORMS = ('GenerateBEVTargets', 'LoadSemanticTargets')
WARMUP_MODES = ('repeat', 'wait')
PRED_KEYS = dict(flow='pred_flow', centerness='pred_centerness', offsets='pred_offset')


def frame_pipeline_cfg(pipeline: Sequence[dict],
                       drop: Sequence[str] = TARGET_TRANSFORMS) -> List[dict]:
    """The test pipeline without the target transforms (a copy)."""
    steps = [copy.deepcopy(dict(t)) for t in pipeline if t['type'] not in tuple(drop)]
    if not any(t['type'] == 'PackBEVInputs' for t in steps):
        raise ValueError('StreamingPredictor: the pipeline has no PackBEVInputs step')
    return steps


def forward_from_img_feats(model, levels: List[Tensor], inputs: Dict[str, Tensor],
                           img_shape: Sequence[int]) -> Dict[str, Tensor]:
    """Everything of ``TGRIP._forward`` after the image features (no semantic head): view
    transform of all T_in frames into the present grid, BEV neck, temporal module (+ ego-motion
    channels), heads.

    Args:
        model (TGRIP): the model.
        levels (list[Tensor]): per level (B, T_in, N, C, H_f, W_f) (``extract_img_feats``).
        inputs (dict): ``cam2img``, ``cam2ego``, ``ego2present``, ``ego_prev2cur``, ``bev_aug``.
        img_shape (tuple[int, int]): (H, W) of the network images.

    Returns:
        dict[str, Tensor]: the head outputs, as ``TGRIP._forward``.
    """
    bev = model.encode_bev(levels, inputs, tuple(img_shape))
    if model.bev_neck is not None:
        bev = model.bev_neck(bev)
    ego = None
    if getattr(model.temporal, 'ego_channels', 0):
        ego = ego_motion_vectors(inputs['ego_prev2cur']).to(bev.dtype)
    return dict(model.head(model.temporal(bev, ego)))


def _sync(device: torch.device) -> None:
    if device.type != 'cpu':
        torch.accelerator.synchronize(device)


class StreamingPredictor:
    """Predict from one frame at a time (N images + calibration + ego pose).

    Each call takes one *frame info*: the per-frame dict that a dataset item holds in its
    ``input_infos`` (``token``, ``scene_token``, ``scene_name``, ``timestamp`` in µs,
    ``ego2global`` (4, 4) and ``cams`` = {camera: ``img_path``, ``cam2img``, ``cam2ego``, ...}),
    and returns the prediction for the window that ends at this frame.

    State: the last T_in - 1 frames' image features (backbone + neck, per level
    (1, 1, N, C, H_f, W_f)), calibration (float32, as the pipeline packs it) and ego pose
    (float64). The state is reset when the scene token changes, when the timestamp gap to the
    previous frame exceeds ``max_gap_s`` or is not positive (an out-of-order stream), and by
    :meth:`reset`.

    Warm-up (the first T_in - 1 frames after a reset, the window not yet full):
        ``'repeat'`` (default): the oldest frame stands in for the missing older frames, e.g.
        at the second frame the window is (f0, f0, f1). Identical to a full-window forward of
        that padded window; the ego motion into a repeated frame is the identity.
        ``'wait'``: no prediction (``None``) until T_in frames have been seen.

    Args:
        model (TGRIP): an eval-mode model (:func:`tgrip.apis.init_model`), with ``model.cfg``
            unless ``pipeline`` is given.
        pipeline (list[dict], optional): the per-frame pipeline; default: the config's test
            pipeline without the target transforms (:func:`frame_pipeline_cfg`).
        num_frames (int, optional): T_in; default: ``len(input_frames)`` of the test dataset
            (consecutive key frames ending at the present, e.g. (-2, -1, 0)).
        warmup (str): ``'repeat'`` or ``'wait'``.
        max_gap_s (float): the largest timestamp step (seconds) still treated as the next
            frame; nuScenes key frames are 0.5 s apart. Default 1.0.
        cam_order (list[str], optional): camera order; default the dataset's.
        backend (RuntimeBackend, optional): run the network on the two graphs of a streaming
            export (:class:`tgrip.apis.RuntimeBackend`: image encoder per frame, BEV graph per
            window) instead of the model; the model still gives the preprocessing and the
            post-processing. None = the PyTorch model.
    """

    def __init__(self, model, pipeline: Optional[Sequence[dict]] = None,
                 num_frames: Optional[int] = None, warmup: str = 'repeat',
                 max_gap_s: float = 1.0, cam_order: Optional[Sequence[str]] = None,
                 backend=None):
        if warmup not in WARMUP_MODES:
            raise ValueError(f'StreamingPredictor: warmup must be one of {WARMUP_MODES}, got '
                             f'{warmup!r}')
        if not max_gap_s > 0:
            raise ValueError(f'StreamingPredictor: max_gap_s must be > 0, got {max_gap_s}')
        cfg = getattr(model, 'cfg', None)
        dataset_cfg = cfg.test_dataloader.dataset if cfg is not None else {}
        if pipeline is None:
            if cfg is None:
                raise ValueError('StreamingPredictor: give `pipeline` or a model built by '
                                 'init_model (it carries model.cfg)')
            pipeline = frame_pipeline_cfg(dataset_cfg.pipeline)
        if num_frames is None:
            frames = tuple(dataset_cfg.get('input_frames', (-2, -1, 0)))
            if list(frames) != list(range(-len(frames) + 1, 1)):
                raise ValueError(f'StreamingPredictor: test_dataloader.dataset.input_frames '
                                 f'{frames} are not consecutive frames ending at 0')
            num_frames = len(frames)
        if num_frames < 1:
            raise ValueError(f'StreamingPredictor: num_frames must be >= 1, got {num_frames}')
        self.model = model
        if backend is not None and backend.split != 'streaming':
            raise ValueError(f'StreamingPredictor: the backend holds a {backend.split!r} export; '
                             'it needs the streaming split (image encoder + BEV graph)')
        self.backend = backend
        self.pipeline = Compose(list(pipeline))
        self.num_frames = int(num_frames)
        self.warmup = warmup
        self.max_gap_s = float(max_gap_s)
        if cam_order is None:
            from tgrip.structures.nuscenes_constants import CAM_ORDER
            cam_order = CAM_ORDER
        self.cam_order = list(cam_order)
        self.bev_grid = dict(getattr(model, 'bev_grid', None) or dataset_cfg.get('bev_grid'))
        self._frames = deque(maxlen=max(self.num_frames - 1, 1))
        self._last = None  # (scene_token, timestamp) of the previous frame

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every cached frame (the next frame starts a new warm-up)."""
        self._frames.clear()
        self._last = None

    @property
    def num_cached(self) -> int:
        """Past frames whose image features are kept."""
        return len(self._frames)

    def _reset_reason(self, info: dict) -> Optional[str]:
        if self._last is None:
            return 'start'
        scene, stamp = self._last
        if info.get('scene_token') != scene:
            return 'scene change'
        if stamp is not None and info.get('timestamp') is not None:
            gap = (int(info['timestamp']) - int(stamp)) * 1e-6
            if gap <= 0:
                return f'timestamp not increasing ({gap:+.3f} s)'
            if gap > self.max_gap_s:
                return f'timestamp gap {gap:.3f} s > max_gap_s {self.max_gap_s}'
        return None

    # ------------------------------------------------------------------ inputs
    def pack_window(self, infos: Sequence[dict]) -> dict:
        """The per-frame pipeline on a window of frame infos (oldest first): the packed item
        (``inputs`` (T, N, ...) tensors, ``data_samples``) that the dataset would give for the
        same window, without targets. Used for single frames here and for full-window
        references in tests and benchmarks."""
        infos = [copy.deepcopy(dict(i)) for i in infos]
        present = infos[-1]
        results = dict(token=present.get('token'), scene_token=present.get('scene_token'),
                       scene_name=present.get('scene_name'), input_infos=infos,
                       output_infos=[], present_ego2global=np.asarray(present['ego2global'],
                                                                      dtype=np.float64),
                       bev_grid=copy.deepcopy(self.bev_grid), cam_order=list(self.cam_order),
                       input_frames=tuple(range(-len(infos) + 1, 1)), output_frames=())
        return self.pipeline(results)

    def window_inputs(self, infos: Sequence[dict]) -> Dict[str, Tensor]:
        """Preprocessed (B = 1) full-window inputs of :meth:`pack_window`, for ``_forward``."""
        packed = self.pack_window(infos)
        data = self.model.data_preprocessor(dict(inputs=[packed['inputs']]), False)
        return data['inputs']

    def _frame_state(self, info: dict) -> dict:
        packed = self.pack_window([info])
        data = self.model.data_preprocessor(dict(inputs=[packed['inputs']]), False)
        inputs = data['inputs']  # imgs (1, 1, N, 3, H, W)
        return dict(imgs=inputs['imgs'], img_shape=tuple(inputs['imgs'].shape[-2:]),
                    cam2img=inputs['cam2img'], cam2ego=inputs['cam2ego'],
                    ego2global=np.asarray(info['ego2global'], dtype=np.float64),
                    token=info.get('token'), meta=packed['data_samples'].metainfo,
                    raw_imgs=packed['inputs']['imgs'][0])

    def _window(self, frames: List[dict]) -> Dict[str, Tensor]:
        """Pose inputs of a window, as :class:`PackBEVInputs` computes them (float64 poses,
        float32 results), batched (B = 1) on the model's device."""
        like = frames[-1]['cam2img']
        ego2global = np.stack([f['ego2global'] for f in frames])
        ego2present = ego_to_present(ego2global, frames[-1]['ego2global'])
        prev2cur = np.repeat(np.eye(4)[None], len(frames), axis=0)
        prev2cur[1:] = future_egomotion(ego2global)[:-1]

        def tensor(a):
            return torch.as_tensor(a, dtype=torch.float32)[None].to(like.device)
        return dict(cam2img=torch.cat([f['cam2img'] for f in frames], 1),
                    cam2ego=torch.cat([f['cam2ego'] for f in frames], 1),
                    ego2present=tensor(ego2present), ego_prev2cur=tensor(prev2cur),
                    bev_aug=torch.eye(4, dtype=torch.float32, device=like.device)[None])

    # ------------------------------------------------------------------ network
    def forward_features(self, levels: List[Tensor], inputs: Dict[str, Tensor],
                         img_shape: Sequence[int]) -> Dict[str, Tensor]:
        """:func:`forward_from_img_feats` with this predictor's model (or backend)."""
        if self.backend is not None:
            return self.backend.forward_from_img_feats(levels, inputs)
        return forward_from_img_feats(self.model, levels, inputs, img_shape)

    def image_features(self, imgs: Tensor) -> List[Tensor]:
        """``model.extract_img_feats`` (or the backend's image-encoder graph) of one frame,
        computed alone (``per_frame``)."""
        if self.backend is not None:
            return self.backend.extract_img_feats(imgs)
        return self.model.extract_img_feats(imgs, per_frame=True)

    def _data_sample(self, outputs: Dict[str, Tensor], meta: dict) -> BEVDataSample:
        instances = predict_instances(outputs['segmentation'], outputs['flow'],
                                      outputs['centerness'], **self.model.postprocess_cfg)
        sample = BEVDataSample(metainfo=meta)
        sample.pred_segmentation = outputs['segmentation'].argmax(2)[0]
        sample.pred_instance = instances[0].long()
        for name, key in PRED_KEYS.items():
            if name in outputs:
                value = outputs[name][0]
                sample.set_field(value[:, 0] if name == 'centerness' else value, key)
        return sample

    @torch.no_grad()
    def __call__(self, info: dict) -> Optional[StreamResult]:
        """Feed one frame; returns its :class:`StreamResult` (``None`` during a ``'wait'``
        warm-up)."""
        timings = {}
        device = next(self.model.parameters()).device
        start = time.perf_counter()
        reason = self._reset_reason(info)
        if reason is not None:
            self._frames.clear()
        self._last = (info.get('scene_token'), info.get('timestamp'))
        frame = self._frame_state(info)
        _sync(device)
        timings['load'] = 1000.0 * (time.perf_counter() - start)

        start = time.perf_counter()
        frame['feats'] = self.image_features(frame.pop('imgs'))
        _sync(device)
        timings['image_features'] = 1000.0 * (time.perf_counter() - start)
        past = list(self._frames) if self.num_frames > 1 else []
        present_imgs = frame.pop('raw_imgs')  # (N, 3, H, W) uint8: for pictures, not cached
        if self.num_frames > 1:
            self._frames.append(frame)
        real = past + [frame]
        if len(real) < self.num_frames and self.warmup == 'wait':
            return None
        window = [real[0]] * (self.num_frames - len(real)) + real

        start = time.perf_counter()
        inputs = self._window(window)
        levels = [torch.cat([f['feats'][lvl] for f in window], 1)
                  for lvl in range(len(frame['feats']))]
        img_shape = frame['img_shape']
        outputs = self.forward_features(levels, inputs, img_shape)
        _sync(device)
        timings['bev_temporal_heads'] = 1000.0 * (time.perf_counter() - start)

        start = time.perf_counter()
        meta = dict(token=info.get('token'), scene_token=info.get('scene_token'),
                    scene_name=info.get('scene_name'), bev_grid=copy.deepcopy(self.bev_grid),
                    img_shape=tuple(img_shape),
                    window_tokens=[f['token'] for f in window])
        sample = self._data_sample(outputs, meta)
        timings['postprocess'] = 1000.0 * (time.perf_counter() - start)
        timings['total'] = sum(timings.values())
        return StreamResult(data_sample=sample, outputs=outputs,
                            window_tokens=[f['token'] for f in window],
                            num_real_frames=len(real), reset=reason is not None,
                            timings_ms=timings, reset_reason=reason, images=present_imgs)
