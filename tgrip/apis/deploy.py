"""From a config and weights to exported graphs, and a runtime backend into a loaded model."""
import os.path as osp
import tempfile
from typing import Optional, Sequence, Tuple, Union

import torch
from mmengine.config import Config

from .backends import BACKEND_NAMES, build_backend
from .inference import init_model
from .onnx_export import (DEFAULT_OPSET, MANIFEST, ExportError, export_model_cfg,
                          export_onnx)
from .optimize import OPTIMIZE_REPORT_ATTR

__all__ = ['pipeline_img_shape', 'build_export_model', 'export_from_config',
           'attach_runtime_backend', 'load_runtime_backend', 'BACKENDS']

# every --backend choice
BACKENDS = ('torch', *BACKEND_NAMES)
DEFAULT_IMG_SHAPE = (448, 800)  # MultiViewImageAug's default final_size


def pipeline_img_shape(cfg: Config, split: str = 'test') -> Tuple[int, int]:
    """(H, W) of the network images of the split's pipeline (``MultiViewImageAug.final_size``,
    its default when the step does not set it)."""
    dataset = (cfg.get(f'{split}_dataloader') or {}).get('dataset') or {}
    for step in dataset.get('pipeline') or ():
        if step.get('type') == 'MultiViewImageAug':
            return tuple(int(s) for s in step.get('final_size', DEFAULT_IMG_SHAPE))
    raise ExportError(f'{split}_dataloader.dataset.pipeline has no MultiViewImageAug step: '
                      'give the image size (--img H W)')


def build_export_model(cfg: Config, weights: Union[None, str, torch.nn.Module] = None,
                       camera_plan: str = 'packed'):
    """The config's model in its exportable form (:func:`export_model_cfg`), eval mode, CPU.

    Args:
        cfg (Config): the (resolved) config.
        weights: a checkpoint path, a built model whose state dict to copy (its training-only
            parts are skipped; not one whose batch norms
            :func:`~tgrip.apis.optimize_for_inference` folded), or None (the model's own
            initialisation).
        camera_plan (str): ``'packed'`` or ``'dense'`` (:func:`export_model_cfg`).
    """
    if (getattr(weights, OPTIMIZE_REPORT_ATTR, None) or {}).get('fold_bn'):
        raise ExportError('the model\'s batch norms were folded (optimize_for_inference): '
                          'export the plain loaded model (no --optimize with --backend); the '
                          'runtimes fold batch norms themselves')
    cfg = Config(dict(cfg))  # a copy: the caller's model config stays as it is
    cfg.model = export_model_cfg(cfg.model, camera_plan)
    if isinstance(weights, str) and not osp.isfile(weights):
        raise FileNotFoundError(f'checkpoint file "{weights}" does not exist')
    model = init_model(cfg, weights if isinstance(weights, str) else None, 'cpu')
    if isinstance(weights, torch.nn.Module):
        own = model.state_dict()
        state = {k: v.detach().cpu() for k, v in weights.state_dict().items() if k in own}
        missing = [k for k in own if k not in state]
        if missing:
            raise ExportError(f'the model lacks {missing[:5]} ({len(missing)} keys) of its '
                              'exportable form')
        model.load_state_dict(state)
    return model.eval()


def export_from_config(cfg: Config, weights: Union[None, str, torch.nn.Module], out_dir: str,
                       split: str = 'full', img_shape: Optional[Sequence[int]] = None,
                       opset: int = DEFAULT_OPSET, num_cams: Optional[int] = None,
                       camera_plan: str = 'packed') -> dict:
    """Export the config's inference network with ``weights`` to ``out_dir``
    (:func:`export_onnx`); ``img_shape`` defaults to the test pipeline's, T_in to the test
    dataset's ``input_frames``, N to its ``cam_order`` (6); ``camera_plan`` as in
    :func:`export_model_cfg`. Returns the manifest."""
    img_shape = tuple(img_shape or pipeline_img_shape(cfg))
    dataset = (cfg.get('test_dataloader') or {}).get('dataset') or {}
    num_frames = len(tuple(dataset.get('input_frames', (-2, -1, 0))))
    if num_cams is None:
        cams = dataset.get('cam_order')
        num_cams = len(cams) if cams else 6
    model = build_export_model(cfg, weights, camera_plan)
    return export_onnx(model, out_dir, img_shape, split=split, opset=opset,
                       num_frames=num_frames, num_cams=num_cams)


def load_runtime_backend(model, backend: str, graph_dir: Optional[str] = None,
                         cfg: Optional[Config] = None, split: str = 'full',
                         img_shape: Optional[Sequence[int]] = None,
                         num_threads: Optional[int] = None):
    """The runtime backend ``backend`` on the exported graphs of ``model``'s weights.

    Args:
        model (TGRIP): loaded weights (the graphs are exported from them).
        backend (str): ``'onnxruntime'``, ``'openvino'`` or ``'openvino-bf16'``.
        graph_dir (str, optional): a folder that already holds an export is used as it is
            (the caller vouches that it holds these weights); an empty or new one receives the
            export; None = a temporary folder that lives as long as the backend.
        cfg (Config, optional): the model's config (default ``model.cfg``).
        split (str): ``'full'`` or ``'streaming'`` (for :class:`StreamingPredictor`).
        img_shape (tuple[int, int], optional): default the test pipeline's.
        num_threads (int, optional): runtime threads (default torch's).

    Returns:
        RuntimeBackend
    """
    inner = getattr(model, 'module', model)
    tmp = None
    if graph_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix='tgrip_graphs_')
        graph_dir = tmp.name
    if not osp.isfile(osp.join(graph_dir, MANIFEST)):
        cfg = cfg if cfg is not None else getattr(inner, 'cfg', None)
        if cfg is None:
            raise ExportError('give the config (cfg=...) or a folder of exported graphs')
        export_from_config(cfg, inner, graph_dir, split=split, img_shape=img_shape)
    runtime = build_backend(backend, graph_dir, num_threads)
    runtime.tmp_dir = tmp  # removed with the backend
    return runtime


def attach_runtime_backend(model, backend: str, graph_dir: Optional[str] = None,
                           cfg: Optional[Config] = None, split: str = 'full',
                           img_shape: Optional[Sequence[int]] = None,
                           num_threads: Optional[int] = None):
    """Make ``model`` (a loaded TGRIP) run its inference forward (``_forward``, hence
    ``predict`` and ``tools/test.py``) on ``backend``; ``'torch'`` detaches any backend. The
    arguments are those of :func:`load_runtime_backend`.

    Returns:
        RuntimeBackend | None: the backend now in ``model.runtime_backend``.
    """
    inner = getattr(model, 'module', model)
    runtime = None
    if backend != 'torch':
        runtime = load_runtime_backend(inner, backend, graph_dir, cfg, split, img_shape,
                                       num_threads)
    inner.runtime_backend = runtime
    return runtime
