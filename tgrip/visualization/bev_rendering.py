"""BEV instance maps over time and the camera strip, in the paper's figure style (white
background, the ego vehicle as a black box, each instance in its colour, its future positions
fainter). RGB uint8; BEV layout: row 0 = front, column 0 = left."""
from typing import Optional, Sequence

import cv2
import numpy as np

from .bev_drawing import PALETTE, label, to_numpy

__all__ = ['EGO_SIZE', 'ego_box_pixels', 'render_instance_future', 'render_camera_strip']

# nuScenes ego vehicle (Renault Zoe) length x width in metres, as in the authors' pictures.
EGO_SIZE = (4.087, 1.562)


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
    ids = to_numpy(ids).astype(np.int64)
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
    imgs = to_numpy(imgs)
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
