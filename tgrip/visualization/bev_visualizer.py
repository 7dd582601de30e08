"""Pictures of instance predictions and semantic BEV maps (paper Figs. 5 and 6).

:class:`BEVInstanceVisualizer` (registered in ``VISUALIZERS``) composes, for one window:

- the 6 present-frame camera images as a strip (2 rows of 3);
- GT and predicted instance maps side by side, in the paper's figure style: white background,
  the present-frame ego vehicle at its true position (the grid centre for symmetric grids) as a
  black box of 4.087 x 1.562 m, every instance in its own colour and its future positions in the
  same colour with increasing transparency (later frames fainter, the present frame on top);
- optionally the semantic maps of the semantic head: a 3-component PCA of the (D, H, W) features
  to RGB (next to the teacher target on the same PCA basis when the sample carries it), and the
  cosine similarity between every cell and text embeddings of prompts ("where are the
  trucks?").

Everything is numpy / OpenCV, RGB uint8; BEV layout: row 0 = front, column 0 = left.
"""
import os
import os.path as osp
from typing import Dict, List, Optional

import cv2
import numpy as np
from mmengine.visualization import Visualizer

from tgrip.registry import VISUALIZERS

from .bev_drawing import label, to_numpy
from .bev_rendering import (EGO_SIZE, ego_box_pixels, render_camera_strip,
                            render_instance_future)
from .picture_layout import fit_row, framed, hstack, row_width, vstack, write_gif
from .semantic_maps import (OFF_CELL_GREY, cosine_similarity_cells, cosine_similarity_map,
                            pca_basis, pca_rgb, predicted_vehicle_cells, semantic_target_map,
                            similarity_picture)

# the helpers are re-exported: their modules are the homes, this is the visualizer's namespace
__all__ = ['BEVInstanceVisualizer', 'render_instance_future', 'render_camera_strip',
           'pca_rgb', 'pca_basis', 'semantic_target_map', 'cosine_similarity_map',
           'ego_box_pixels', 'write_gif', 'EGO_SIZE', 'predicted_vehicle_cells',
           'similarity_picture', 'hstack', 'vstack', 'OFF_CELL_GREY']

# which cells a similarity picture shows
_SIMILARITY_CELLS = ('predicted', 'all')


@VISUALIZERS.register_module()
class BEVInstanceVisualizer(Visualizer):
    """mmengine Visualizer for BEV instance prediction windows.

    Args:
        bev_grid (dict, optional): the grid (places the ego box); else taken from the data
            sample's ``bev_grid`` meta.
        scale (int): pixels per BEV cell.
        cam_height (int): height of each camera tile.
        min_alpha (float): opacity of the last future frame.
        similarity_range (tuple): colour range of the cosine-similarity heatmaps (viridis).
        similarity_cells (str): where the prompt-similarity heatmaps are drawn: ``'predicted'``
            (default) the present frame's predicted vehicle cells (the rest dark grey) when the
            sample has ``pred_segmentation``, else every cell; ``'all'`` every cell. The
            question of the paper's query figure is "which of the vehicles is a truck": the
            semantic head is supervised on vehicle cells only (the zero-background policy of
            the paper's Algorithm 1), so off the vehicles its similarity carries no meaning.
        Remaining arguments go to :class:`mmengine.visualization.Visualizer` (``name``,
        ``vis_backends``, ``save_dir``).
    """

    def __init__(self, name: str = 'visualizer', bev_grid: Optional[dict] = None,
                 scale: int = 3, cam_height: int = 96, min_alpha: float = 0.2,
                 similarity_range=(0.0, 1.0), similarity_cells: str = 'predicted', **kwargs):
        super().__init__(name=name, **kwargs)
        if similarity_cells not in _SIMILARITY_CELLS:
            raise ValueError(f'BEVInstanceVisualizer: similarity_cells must be one of '
                             f'{_SIMILARITY_CELLS}, got {similarity_cells!r}')
        self.similarity_cells = similarity_cells
        self.bev_grid = bev_grid
        self.scale = scale
        self.cam_height = cam_height
        self.min_alpha = min_alpha
        self.similarity_range = tuple(similarity_range)
        self.layout: List[tuple] = []  # the panels of the last picture (see compose)

    # -- panels -------------------------------------------------------------------------------
    def instance_panels(self, data_sample, draw_gt: bool = True, draw_pred: bool = True,
                        names: Optional[list] = None) -> List[np.ndarray]:
        """GT and / or predicted instance pictures (their titles appended to ``names``)."""
        grid = self.bev_grid or data_sample.metainfo.get('bev_grid')
        panels = []
        for key, title in (('gt_instance', 'GT'), ('pred_instance', 'prediction')):
            if (key == 'gt_instance' and not draw_gt) or (key == 'pred_instance' and not draw_pred):
                continue
            if key in data_sample:
                pic = render_instance_future(data_sample.get(key), grid, self.scale,
                                             self.min_alpha)
                panels.append(framed(label(pic, title)))
                if names is not None:
                    names.append(title)
        return panels

    def semantic_panels(self, semantic, text_embeddings: Optional[Dict[str, np.ndarray]] = None,
                        mask=None, target=None, names: Optional[list] = None,
                        cells: Optional[np.ndarray] = None) -> List[np.ndarray]:
        """PCA of the (D, H, W) semantic features and one similarity heatmap per prompt.

        With ``target`` (:func:`semantic_target_map` of the sample) two panels come first: the
        teacher target, PCA fitted on its vehicle cells (>= 2 distinct embeddings), and the
        prediction on those cells projected on the same basis (same colour = same direction in
        the teacher's space), titled with the mean cosine similarity there. Background is
        white, vehicle cells without an embedding (ignored by the loss) grey. The full-map PCA
        of the prediction (its own basis, every cell) follows, as in the paper's Fig. 6.
        The similarity heatmaps are drawn on ``cells`` ((H, W) bool, the rest dark grey; None:
        every cell). The panels' titles are appended to ``names`` when given.
        """
        up = lambda im: cv2.resize(im, None, fx=self.scale, fy=self.scale,  # noqa: E731
                                   interpolation=cv2.INTER_NEAREST)
        panels, basis = [], None
        if target is not None:
            t_map, index, ignore = target
            fg = index > 0
            if len(np.unique(index[fg])) >= 2:
                basis = pca_basis(t_map, fg, unit=True)
                pic = pca_rgb(t_map, basis=basis)
                pic[~fg] = 255
                pic[ignore] = 190
                panels.append(framed(label(up(pic), 'teacher target PCA')))
                if names is not None:
                    names.append('teacher target PCA')
                if semantic is not None:  # the prediction where the target is defined
                    pic = pca_rgb(semantic, basis=basis)
                    pic[~fg] = 255
                    pic[ignore] = 190
                    cos = cosine_similarity_cells(semantic, t_map)[fg].mean()
                    panels.append(framed(label(up(pic), f'predicted there, cos {cos:.2f}')))
                    if names is not None:
                        names.append('predicted there')
        if semantic is not None:
            panels.append(framed(label(up(pca_rgb(semantic, mask, unit=True)),
                                       'semantic PCA')))
            if names is not None:
                names.append('semantic PCA')
            lo, hi = self.similarity_range
            for prompt, emb in (text_embeddings or {}).items():
                sim = cosine_similarity_map(semantic, emb)
                panels.append(framed(label(up(similarity_picture(sim, lo, hi, cells)),
                                           f'sim: {prompt}')))
                if names is not None:
                    names.append(f'sim: {prompt}')
        return panels

    def _similarity_cells(self, data_sample) -> Optional[np.ndarray]:
        """The cells the similarity heatmaps are drawn on (``similarity_cells``)."""
        if self.similarity_cells == 'all':
            return None
        return predicted_vehicle_cells(data_sample)

    def compose(self, data_sample, cameras=None, semantic=None, text_embeddings=None,
                draw_gt: bool = True, draw_pred: bool = True) -> np.ndarray:
        """The full picture of one window (RGB uint8).

        Two rows: the 6 cameras | GT | prediction, then [teacher target | predicted there |]
        semantic PCA | one similarity map per prompt. The canvas is as wide as the wider row
        at its natural size (BEV panels at ``scale`` pixels per cell, the camera strip as tall
        as the BEV panels); each row is then scaled, aspect kept, to that full width, so no
        panel leaves the canvas half empty. ``self.layout`` lists the panels drawn:
        ``[(name, (x0, y0, x1, y1)), ...]`` in picture pixels.
        """
        top, names = [], []
        if cameras is not None:
            top.append(render_camera_strip(cameras, data_sample.metainfo.get('cam_order'),
                                           self.cam_height))
            names.append('cameras')
        top += self.instance_panels(data_sample, draw_gt, draw_pred, names=names)
        rows = [(top, names, {0} if cameras is not None else set())] if top else []
        if semantic is not None:  # [teacher target PCA |] PCA | similarity per prompt
            sem_names = []
            panels = self.semantic_panels(semantic, text_embeddings,
                                          target=semantic_target_map(data_sample),
                                          names=sem_names, cells=self._similarity_cells(
                                              data_sample))
            rows.append((panels, sem_names, set()))
        if not rows:
            raise ValueError('BEVInstanceVisualizer: nothing to draw (no cameras, instance maps '
                             'or semantic features)')
        title = f'{data_sample.metainfo.get("scene_name", "")} ' \
                f'{str(data_sample.metainfo.get("token", ""))[:8]}'.strip()
        return self._assemble(rows, title)

    def _assemble(self, rows, title: str = '', gap: int = 4) -> np.ndarray:
        """Rows of ``(panels, names, photo indices)`` -> one picture: the canvas is as wide as
        the widest row at its natural size, every row is scaled to that width (aspect kept),
        and ``self.layout`` records each panel's box; a 16-pixel title line on top."""
        width = max(row_width(parts, max(p.shape[0] for p in parts), gap)
                    for parts, _, _ in rows)
        y = 16 if title else 0
        fitted, self.layout = [], []
        for parts, part_names, photos in rows:
            row, boxes = fit_row(parts, width, gap, photos)
            self.layout += [(n, (x0, y + y0, x1, y + y1)) for n, (x0, y0, x1, y1)
                            in zip(part_names, boxes)]
            fitted.append(row)
            y += row.shape[0] + gap
        picture = vstack(fitted, gap)
        if title:
            picture = vstack([label(np.full((16, picture.shape[1], 3), 255, np.uint8), title),
                              picture], gap=0)
        return picture

    def compose_query(self, data_sample, prompt: str, semantic, embedding,
                      cameras=None) -> np.ndarray:
        """The open-vocabulary BEV query of one window (RGB uint8): the cameras, then the cosine
        similarity of every cell with ``embedding`` (the (D,) text embedding of ``prompt``; the
        present-frame predicted instances outlined in white; see ``similarity_cells``), GT |
        prediction. Each row fills
        the canvas width as in :meth:`compose`; ``self.layout`` lists the panels."""
        sim = cosine_similarity_map(semantic, embedding)
        lo, hi = self.similarity_range
        cells = self._similarity_cells(data_sample)
        pic = cv2.resize(similarity_picture(sim, lo, hi, cells), None, fx=self.scale,
                         fy=self.scale, interpolation=cv2.INTER_NEAREST)
        if 'pred_instance' in data_sample:
            ids = to_numpy(data_sample.get('pred_instance')).astype(np.int64)
            frames = list(data_sample.metainfo.get('output_frames') or [0])
            present = ids[frames.index(0) if 0 in frames else 0] if ids.ndim == 3 else ids
            mask = cv2.resize((present > 0).astype(np.uint8), (pic.shape[1], pic.shape[0]),
                              interpolation=cv2.INTER_NEAREST)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(pic, contours, -1, (255, 255, 255), 1)
        names = [f'"{prompt}"']
        where = ', pred. vehicles' if cells is not None else ''
        bottom = [framed(label(pic, f'"{prompt}" cos {lo:g}..{hi:g}{where}'))]
        bottom += self.instance_panels(data_sample, names=names)
        rows = []
        if cameras is not None:
            rows.append(([render_camera_strip(cameras, data_sample.metainfo.get('cam_order'),
                                              self.cam_height)], ['cameras'], {0}))
        rows.append((bottom, names, set()))
        title = f'query "{prompt}": {data_sample.metainfo.get("scene_name", "")} ' \
                f'{str(data_sample.metainfo.get("token", ""))[:8]}'
        return self._assemble(rows, title.strip())

    def add_datasample(self, name: str, image=None, data_sample=None, draw_gt: bool = True,
                       draw_pred: bool = True, show: bool = False, wait_time: float = 0,
                       out_file: Optional[str] = None, step: int = 0, semantic=None,
                       text_embeddings=None) -> np.ndarray:
        """Draw one window (``image``: the present cameras, (N, H, W, 3) or (N, 3, H, W)).

        Writes ``out_file`` (PNG) if given, else hands the picture to the vis backends.
        """
        picture = self.compose(data_sample, image, semantic, text_embeddings, draw_gt,
                               draw_pred)
        self.set_image(picture)
        if show:
            self.show(picture, win_name=name, wait_time=wait_time)
        if out_file is not None:
            os.makedirs(osp.dirname(osp.abspath(out_file)), exist_ok=True)
            cv2.imwrite(out_file, picture[..., ::-1])
        else:
            self.add_image(name, picture, step)
        return picture
