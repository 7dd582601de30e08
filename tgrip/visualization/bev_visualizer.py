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
from typing import Dict, List, Optional, Sequence

import cv2
import numpy as np
import torch
from mmengine.visualization import Visualizer

from tgrip.registry import VISUALIZERS

from .bev_drawing import PALETTE, heatmap, label

__all__ = ['BEVInstanceVisualizer', 'render_instance_future', 'render_camera_strip',
           'pca_rgb', 'pca_basis', 'semantic_target_map', 'cosine_similarity_map',
           'ego_box_pixels', 'write_gif', 'EGO_SIZE', 'predicted_vehicle_cells',
           'similarity_picture']

# nuScenes ego vehicle (Renault Zoe) length x width in metres, as in the authors' pictures.
EGO_SIZE = (4.087, 1.562)


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def ego_box_pixels(bev_grid: dict, scale: int, size=EGO_SIZE) -> np.ndarray:
    """Pixel corners (4, 2) (x = column, y = row) of the ego box in a picture at ``scale``."""
    from tgrip.geometry.bev_grid import metric_to_cell
    length, width = size
    corners = np.array([[length / 2, width / 2], [length / 2, -width / 2],
                        [-length / 2, -width / 2], [-length / 2, width / 2]])
    rc = metric_to_cell(corners, bev_grid)
    return np.stack([(rc[:, 1] + 0.5) * scale, (rc[:, 0] + 0.5) * scale], axis=1)


def render_instance_future(ids, bev_grid: Optional[dict] = None, scale: int = 3,
                           min_alpha: float = 0.2, draw_ego: bool = True,
                           trajectories: bool = True) -> np.ndarray:
    """(T, H, W) instance ids over time -> one (H·s, W·s, 3) RGB picture.

    Frame 0 (the present) is opaque, frame t is blended with alpha going linearly from 1 to
    ``min_alpha`` at the last frame; frames are painted from the last to the present so the
    present is on top. Each id keeps its palette colour over time; a thin line joins the
    centres of an id over time when ``trajectories``. The ego box is drawn in black.
    """
    ids = _np(ids).astype(np.int64)
    if ids.ndim == 2:
        ids = ids[None]
    t_out, h, w = ids.shape
    canvas = np.full((h, w, 3), 255.0, dtype=np.float32)
    alphas = np.linspace(1.0, min_alpha, t_out) if t_out > 1 else np.ones(1)
    for t in range(t_out - 1, -1, -1):
        mask = ids[t] > 0
        if not mask.any():
            continue
        colours = PALETTE[(ids[t][mask] - 1) % len(PALETTE)].astype(np.float32)
        canvas[mask] = alphas[t] * colours + (1.0 - alphas[t]) * canvas[mask]
    out = cv2.resize(canvas.round().astype(np.uint8), (w * scale, h * scale),
                     interpolation=cv2.INTER_NEAREST)
    if trajectories and t_out > 1:
        for inst in np.unique(ids[ids > 0]):
            pts = []
            for t in range(t_out):
                rows, cols = np.nonzero(ids[t] == inst)
                if len(rows):
                    pts.append(((cols.mean() + 0.5) * scale, (rows.mean() + 0.5) * scale))
            if len(pts) > 1:
                colour = tuple(int(v) for v in (PALETTE[(inst - 1) % len(PALETTE)] * 0.6))
                cv2.polylines(out, [np.round(np.array(pts)).astype(np.int32)], False, colour,
                              1, cv2.LINE_AA)
    if draw_ego and bev_grid is not None:
        box = np.round(ego_box_pixels(bev_grid, scale)).astype(np.int32)
        cv2.fillPoly(out, [box], (0, 0, 0))
    return out


def render_camera_strip(imgs, cam_order: Optional[Sequence[str]] = None,
                        height: int = 96) -> np.ndarray:
    """(N, H, W, 3) or (N, 3, H, W) images (uint8 or 0..255 floats) -> 2 rows x 3 cameras."""
    imgs = _np(imgs)
    if imgs.ndim == 4 and imgs.shape[1] == 3 and imgs.shape[-1] != 3:
        imgs = imgs.transpose(0, 2, 3, 1)
    tiles = []
    for n, img in enumerate(imgs):
        img = np.clip(img, 0, 255).astype(np.uint8)
        img = cv2.resize(img, (max(1, int(round(img.shape[1] * height / img.shape[0]))), height))
        tiles.append(label(img, cam_order[n]) if cam_order is not None and n < len(cam_order)
                     else img)
    while len(tiles) % 3:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    return np.concatenate(rows, axis=0)


def _unit_cells(feats: torch.Tensor) -> torch.Tensor:
    """(D, H, W) -> the same with every cell scaled to unit norm (zero cells stay zero): the
    cosine loss ignores the scale, so the pictures do too."""
    return feats / feats.norm(dim=0, keepdim=True).clamp_min(1e-12)


def pca_basis(features, mask=None, unit: bool = True) -> dict:
    """A 3-component PCA of the (D, H, W) features fitted on the ``mask`` cells (all when None):
    ``dict(mean (D,), components (3, D), lo (3,), hi (3,), unit)``; lo / hi are the range of
    the fitted cells along each component. Hand-written (an exact thin SVD in torch) rather than
    sklearn, which the project does not otherwise need."""
    feats = torch.as_tensor(_np(features), dtype=torch.float64)
    if unit:
        feats = _unit_cells(feats)
    d = feats.shape[0]
    x = feats.reshape(d, -1).T  # (HW, D)
    sel = torch.ones(x.shape[0], dtype=torch.bool) if mask is None else \
        torch.as_tensor(_np(mask).reshape(-1).astype(bool))
    if not bool(sel.any()):
        sel = torch.ones(x.shape[0], dtype=torch.bool)
    fit = x[sel]
    mean = fit.mean(0)
    _, _, v = torch.linalg.svd(fit - mean, full_matrices=False)
    comps = torch.zeros(3, d, dtype=torch.float64)
    k = min(3, v.shape[0])
    comps[:k] = v[:k]
    proj = (fit - mean) @ comps.T
    return dict(mean=mean, components=comps, lo=proj.min(0).values, hi=proj.max(0).values,
                unit=unit)


def pca_rgb(features, mask=None, basis: Optional[dict] = None, unit: bool = False) -> np.ndarray:
    """(D, H, W) features -> (H, W, 3) uint8: the first 3 principal components, each min-max
    scaled to 0..255.

    Without ``basis`` the PCA is fitted here (on the ``mask`` cells when given, e.g. to ignore
    background; ``unit`` normalises every cell first). With a ``basis`` from :func:`pca_basis`
    (e.g. fitted on the teacher targets) the features are projected on it and scaled by its
    range, so two maps drawn with one basis have comparable colours.
    """
    if basis is None:
        basis = pca_basis(features, mask, unit)
    feats = torch.as_tensor(_np(features), dtype=torch.float64)
    if basis['unit']:
        feats = _unit_cells(feats)
    d, h, w = feats.shape
    proj = (feats.reshape(d, -1).T - basis['mean']) @ basis['components'].T  # (HW, 3)
    span = basis['hi'] - basis['lo']
    # a component without spread (fewer than 4 distinct fitted vectors) is rounding noise: grey
    flat = span <= 1e-6 * span.max().clamp_min(1e-12)
    rgb = ((proj - basis['lo']) / torch.where(flat, torch.ones_like(span), span)).clamp(0, 1)
    rgb[:, flat] = 0.5
    rgb = rgb.numpy()
    return (rgb.reshape(h, w, 3) * 255).round().astype(np.uint8)


def semantic_target_map(data_sample):
    """The teacher target of a data sample packed with the semantic-GT transform:
    ``((D, H, W) float32 map = table[index], (H, W) int64 index, (H, W) bool ignore)``, or None
    when the sample has no ``gt_semantic_index`` / ``gt_semantic_table``."""
    if data_sample is None or 'gt_semantic_index' not in data_sample or \
            'gt_semantic_table' not in data_sample:
        return None
    index = _np(data_sample.gt_semantic_index).astype(np.int64)
    table = _np(data_sample.gt_semantic_table).astype(np.float32)
    ignore = _np(data_sample.gt_semantic_ignore).astype(bool) \
        if 'gt_semantic_ignore' in data_sample else np.zeros(index.shape, bool)
    return np.moveaxis(table[index], -1, 0), index, ignore


def cosine_similarity_cells(features, other) -> np.ndarray:
    """Two (D, H, W) maps -> (H, W) cosine similarity of every cell (0 where either is zero)."""
    a = torch.as_tensor(_np(features), dtype=torch.float32)
    b = torch.as_tensor(_np(other), dtype=torch.float32)
    if a.shape != b.shape:
        raise ValueError(f'feature maps differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}')
    return torch.nn.functional.cosine_similarity(a, b, dim=0, eps=1e-12).numpy()


def cosine_similarity_map(features, text_embedding) -> np.ndarray:
    """(D, H, W) features and a (D,) embedding -> (H, W) cosine similarity in [-1, 1]."""
    feats = torch.as_tensor(_np(features), dtype=torch.float32)
    emb = torch.as_tensor(_np(text_embedding), dtype=torch.float32).reshape(-1, 1, 1)
    if emb.shape[0] != feats.shape[0]:
        raise ValueError(f'text embedding width {emb.shape[0]} != feature width '
                         f'{feats.shape[0]} (the semantic head and the teacher must match)')
    return torch.nn.functional.cosine_similarity(feats, emb.expand_as(feats), dim=0).numpy()


def _pad_to(img: np.ndarray, height: int = None, width: int = None) -> np.ndarray:
    h, w = img.shape[:2]
    return np.pad(img, ((0, max(0, (height or h) - h)), (0, max(0, (width or w) - w)), (0, 0)),
                  constant_values=255)


def hstack(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    height = max(i.shape[0] for i in images)
    parts = []
    for n, img in enumerate(images):
        parts.append(_pad_to(img, height))
        if n < len(images) - 1:
            parts.append(np.full((height, gap, 3), 255, np.uint8))
    return np.concatenate(parts, axis=1)


def vstack(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    width = max(i.shape[1] for i in images)
    parts = []
    for n, img in enumerate(images):
        parts.append(_pad_to(img, width=width))
        if n < len(images) - 1:
            parts.append(np.full((gap, width, 3), 255, np.uint8))
    return np.concatenate(parts, axis=0)


def _row_width(parts: Sequence[np.ndarray], height: int, gap: int) -> int:
    """Width of ``parts`` side by side, each scaled (aspect kept) to ``height``."""
    return int(round(sum(p.shape[1] * height / p.shape[0] for p in parts))) + \
        gap * (len(parts) - 1)


def _fit_row(parts: Sequence[np.ndarray], width: int, gap: int, photos=frozenset()):
    """``parts`` side by side, scaled to one height so that the row is ``width`` wide.

    BEV panels are scaled with nearest neighbours (cells stay sharp), the parts whose index is in
    ``photos`` (the camera strip) with area / linear interpolation. Returns the row (RGB uint8)
    and each part's box ``(x0, y0, x1, y1)`` in it.
    """
    aspect = sum(p.shape[1] / p.shape[0] for p in parts)
    height = max(1, int((width - gap * (len(parts) - 1)) / aspect))
    scaled, boxes, x = [], [], 0
    for i, part in enumerate(parts):
        w = max(1, int(round(part.shape[1] * height / part.shape[0])))
        if (w, height) != (part.shape[1], part.shape[0]):
            grow = height > part.shape[0]
            interp = (cv2.INTER_LINEAR if grow else cv2.INTER_AREA) if i in photos \
                else cv2.INTER_NEAREST
            part = cv2.resize(part, (w, height), interpolation=interp)
        scaled.append(part)
        boxes.append((x, 0, x + w, height))
        x += w + gap
    return hstack(scaled, gap), boxes


def _frame(img: np.ndarray) -> np.ndarray:
    out = img.copy()
    cv2.rectangle(out, (0, 0), (out.shape[1] - 1, out.shape[0] - 1), (0, 0, 0), 1)
    return out


def write_gif(frames: Sequence[np.ndarray], path: str, duration_ms: int = 500) -> str:
    """RGB uint8 frames (padded to one size) -> an animated GIF (Pillow), looping."""
    from PIL import Image
    if not frames:
        raise ValueError('write_gif: no frames')
    height = max(f.shape[0] for f in frames)
    width = max(f.shape[1] for f in frames)
    images = [Image.fromarray(_pad_to(f, height, width)) for f in frames]
    os.makedirs(osp.dirname(osp.abspath(path)), exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration_ms, loop=0)
    return path


_SIMILARITY_CELLS = ('predicted', 'all')
OFF_CELL_GREY = (60, 60, 60)  # similarity heatmaps: cells outside the predicted vehicles


def predicted_vehicle_cells(data_sample) -> Optional[np.ndarray]:
    """(H, W) bool: the present frame's predicted vehicle cells (``pred_segmentation`` > 0),
    or None when the sample has no prediction."""
    if 'pred_segmentation' not in data_sample:
        return None
    seg = _np(data_sample.get('pred_segmentation')).astype(np.int64)
    if seg.ndim == 3:
        frames = list(data_sample.metainfo.get('output_frames') or [0])
        seg = seg[frames.index(0) if 0 in frames else 0]
    return seg > 0


def similarity_picture(sim: np.ndarray, lo: float, hi: float,
                       cells: Optional[np.ndarray] = None) -> np.ndarray:
    """(H, W) cosine similarity -> RGB heatmap in [lo, hi]; outside ``cells`` (bool (H, W))
    dark grey."""
    pic = heatmap(sim, lo, hi)
    if cells is not None:
        pic[~cells] = OFF_CELL_GREY
    return pic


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
                panels.append(_frame(label(pic, title)))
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
                panels.append(_frame(label(up(pic), 'teacher target PCA')))
                if names is not None:
                    names.append('teacher target PCA')
                if semantic is not None:  # the prediction where the target is defined
                    pic = pca_rgb(semantic, basis=basis)
                    pic[~fg] = 255
                    pic[ignore] = 190
                    cos = cosine_similarity_cells(semantic, t_map)[fg].mean()
                    panels.append(_frame(label(up(pic), f'predicted there, cos {cos:.2f}')))
                    if names is not None:
                        names.append('predicted there')
        if semantic is not None:
            panels.append(_frame(label(up(pca_rgb(semantic, mask, unit=True)),
                                       'semantic PCA')))
            if names is not None:
                names.append('semantic PCA')
            lo, hi = self.similarity_range
            for prompt, emb in (text_embeddings or {}).items():
                sim = cosine_similarity_map(semantic, emb)
                panels.append(_frame(label(up(similarity_picture(sim, lo, hi, cells)),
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
        width = max(_row_width(parts, max(p.shape[0] for p in parts), gap)
                    for parts, _, _ in rows)
        y = 16 if title else 0
        fitted, self.layout = [], []
        for parts, part_names, photos in rows:
            row, boxes = _fit_row(parts, width, gap, photos)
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
            ids = _np(data_sample.get('pred_instance')).astype(np.int64)
            frames = list(data_sample.metainfo.get('output_frames') or [0])
            present = ids[frames.index(0) if 0 in frames else 0] if ids.ndim == 3 else ids
            mask = cv2.resize((present > 0).astype(np.uint8), (pic.shape[1], pic.shape[0]),
                              interpolation=cv2.INTER_NEAREST)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(pic, contours, -1, (255, 255, 255), 1)
        names = [f'"{prompt}"']
        where = ', pred. vehicles' if cells is not None else ''
        bottom = [_frame(label(pic, f'"{prompt}" cos {lo:g}..{hi:g}{where}'))]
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
