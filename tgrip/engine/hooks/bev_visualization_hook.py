"""Write pictures of the predictions during validation / testing (``tools/test.py --show-dir``).

The mmdet3d pattern: ``default_hooks.visualization = dict(type='BEVVisualizationHook',
draw=False)`` in every config; ``tools/test.py --show-dir DIR`` sets ``draw=True`` and
``test_out_dir=DIR``, and the test run writes one PNG per window under
``<work_dir>/<timestamp>/DIR/`` plus one GIF per scene (windows in loader order).
"""
import os
import os.path as osp
from typing import Optional, Sequence

from mmengine.dist import is_main_process
from mmengine.hooks import Hook

from tgrip.registry import HOOKS
from tgrip.utils.path_safety import path_inside, safe_filename

__all__ = ['BEVVisualizationHook']


@HOOKS.register_module()
class BEVVisualizationHook(Hook):
    """Draw GT and predicted instances (and the cameras) of val / test windows.

    Args:
        draw (bool): draw at all (False by default: tools/test.py --show-dir switches it on).
        interval (int): draw every ``interval``-th batch of validation (test: every batch).
        show (bool): display the pictures in a window.
        wait_time (float): seconds a shown picture stays.
        test_out_dir (str, optional): folder under ``<work_dir>/<timestamp>`` for the test
            pictures; None = hand them to the vis backends.
        gif (bool): also write one GIF per scene of the test windows.
        max_windows (int, optional): stop drawing after this many test windows.
        semantic (bool): also draw the semantic maps (one more forward per batch with the
            semantic head; only for models that have it).
        prompts (Sequence[str]): text prompts of the similarity maps (need ``semantic`` and a
            config ``semantic_teacher`` with a text tower).
    """

    priority = 'NORMAL'

    def __init__(self, draw: bool = False, interval: int = 50, show: bool = False,
                 wait_time: float = 0.0, test_out_dir: Optional[str] = None, gif: bool = True,
                 max_windows: Optional[int] = None, semantic: bool = False,
                 prompts: Sequence[str] = ()):
        self.draw = draw
        self.interval = interval
        self.show = show
        self.wait_time = wait_time
        self.test_out_dir = test_out_dir
        self.gif = gif
        self.max_windows = max_windows
        self.semantic = semantic
        self.prompts = list(prompts)
        self._visualizer = None
        self._text = None
        self._scene = None
        self._frames = []
        self._count = 0
        self.written = []

    # -- helpers ------------------------------------------------------------------------------
    def _get_visualizer(self, runner):
        from tgrip.visualization import BEVInstanceVisualizer
        vis = getattr(runner, 'visualizer', None)
        if isinstance(vis, BEVInstanceVisualizer):
            return vis
        if self._visualizer is None:  # the config's visualizer is a plain one: draw with ours
            self._visualizer = BEVInstanceVisualizer(
                name=f'bev_visualization_hook_{id(self)}',
                vis_backends=None, save_dir=None)
        return self._visualizer

    def _text_embeddings(self, runner):
        if self._text is None:
            from tgrip.visualization.semantic_query import prompt_embeddings
            teacher = runner.cfg.get('semantic_teacher')
            teacher = teacher.to_dict() if hasattr(teacher, 'to_dict') else teacher
            self._text = prompt_embeddings(teacher, self.prompts) if self.prompts else {}
        return self._text

    def _draw_batch(self, runner, data_batch, outputs, out_dir=None, step=0, prefix='val'):
        from tgrip.visualization.semantic_query import present_cameras, semantic_features
        vis = self._get_visualizer(runner)
        semantic = semantic_features(runner.model, data_batch) if self.semantic else None
        text = self._text_embeddings(runner) if semantic is not None else None
        imgs = data_batch['inputs']['imgs'] if isinstance(data_batch, dict) else None
        for i, sample in enumerate(outputs):
            if self.max_windows is not None and self._count >= self.max_windows:
                return
            cams = present_cameras(imgs[i], sample) if imgs is not None else None
            meta = sample.metainfo
            idx = meta.get('sample_idx')
            # tokens and scene names come from the infos: plain names inside out_dir only
            name = safe_filename(f'{prefix}_{idx:05d}_{str(meta.get("token", ""))[:8]}'
                                 if isinstance(idx, int) else f'{prefix}_{step:05d}_{i}')
            out_file = path_inside(out_dir, f'{name}.png') if out_dir else None
            picture = vis.add_datasample(name, cams, sample, show=self.show,
                                         wait_time=self.wait_time, out_file=out_file,
                                         step=step,
                                         semantic=semantic[i] if semantic is not None else None,
                                         text_embeddings=text)
            self._count += 1
            if out_file:
                self.written.append(out_file)
                if self.gif:
                    scene = meta.get('scene_name') or meta.get('scene_token') or 'scene'
                    if scene != self._scene:
                        self._flush_gif(out_dir)
                        self._scene = scene
                    self._frames.append(picture)

    def _flush_gif(self, out_dir):
        if self._frames and out_dir:
            from tgrip.visualization import write_gif
            path = path_inside(out_dir, f'{safe_filename(self._scene, "scene")}.gif')
            write_gif(self._frames, path)
            self.written.append(path)
        self._frames = []

    # -- hook points --------------------------------------------------------------------------
    def after_val_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        if not self.draw or not is_main_process() or batch_idx % self.interval:
            return
        self._draw_batch(runner, data_batch, outputs[:1], step=runner.iter, prefix='val')

    def before_test_epoch(self, runner) -> None:
        self._scene, self._frames, self._count = None, [], 0

    def after_test_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        if not self.draw or not is_main_process():
            return
        out_dir = None
        if self.test_out_dir is not None:
            out_dir = osp.join(runner.work_dir, runner.timestamp, self.test_out_dir)
            os.makedirs(out_dir, exist_ok=True)
        self._draw_batch(runner, data_batch, outputs, out_dir, step=batch_idx, prefix='test')

    def after_test_epoch(self, runner, metrics=None) -> None:
        if self.draw and self.test_out_dir is not None and is_main_process():
            self._flush_gif(osp.join(runner.work_dir, runner.timestamp, self.test_out_dir))
