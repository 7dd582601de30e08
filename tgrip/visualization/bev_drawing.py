"""Small drawing helpers for BEV maps and camera images (numpy / OpenCV, RGB uint8).

Written by hand: colouring instance ids, flow arrows and projected 3D boxes is a few lines of
OpenCV each, and no library ships these BEV conventions (row 0 = front, column 0 = left).
"""
from typing import Optional, Sequence

import cv2
import numpy as np
import torch

# Distinct colours (Kelly's list, without white/black), indexed by instance id.
PALETTE = np.array([
    [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
    [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
    [0, 128, 128], [220, 190, 255], [170, 110, 40], [255, 250, 200], [128, 0, 0],
    [170, 255, 195], [128, 128, 0], [255, 215, 180], [0, 0, 128], [128, 128, 128]],
    dtype=np.uint8)


def to_numpy(x) -> np.ndarray:
    """A tensor (any device) or array-like as a numpy array."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def instance_colours(ids: np.ndarray, background=(255, 255, 255)) -> np.ndarray:
    """(H, W) int ids → (H, W, 3) uint8 RGB; id 0 is the background colour."""
    out = PALETTE[(ids.astype(np.int64) - 1) % len(PALETTE)]
    out[ids == 0] = background
    return out


def heatmap(values: np.ndarray, vmin: float = 0.0, vmax: float = 1.0,
            colormap: int = cv2.COLORMAP_VIRIDIS) -> np.ndarray:
    """(H, W) float → (H, W, 3) uint8 RGB with an OpenCV colormap."""
    scaled = np.clip((values - vmin) / max(vmax - vmin, 1e-12), 0, 1)
    bgr = cv2.applyColorMap((scaled * 255).astype(np.uint8), colormap)
    return bgr[..., ::-1].copy()


def draw_flow_arrows(canvas: np.ndarray, flow: np.ndarray, step: int = 6,
                     ignore: float = 255.0, colour=(0, 0, 0), scale: int = 1) -> np.ndarray:
    """Draw flow (2, H, W) as arrows (channel 0 = Δcolumn, 1 = Δrow) every ``step`` cells.

    ``canvas`` is (H·scale, W·scale, 3); arrows start at a cell and end where the flow points.
    """
    out = canvas.copy()
    valid = (flow[0] != ignore) & (flow[1] != ignore)
    rows, cols = np.nonzero(valid)
    keep = (rows % step == 0) & (cols % step == 0)
    for r, c in zip(rows[keep], cols[keep]):
        start = (int((c + 0.5) * scale), int((r + 0.5) * scale))
        end = (int((c + flow[0, r, c] + 0.5) * scale), int((r + flow[1, r, c] + 0.5) * scale))
        cv2.arrowedLine(out, start, end, colour, 1, tipLength=0.3)
    return out


def box_corners_global(translation: Sequence[float], size: Sequence[float],
                       rotation_wxyz: Sequence[float]) -> np.ndarray:
    """The 8 corners (8, 3) of a nuScenes box (centre, size w l h, quaternion w x y z)."""
    from pyquaternion import Quaternion
    w, l, h = size
    x = np.array([1, 1, 1, 1, -1, -1, -1, -1]) * l / 2
    y = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * w / 2
    z = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * h / 2
    corners = np.stack([x, y, z], axis=1) @ Quaternion(rotation_wxyz).rotation_matrix.T
    return corners + np.asarray(translation)


BOX_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5),
             (2, 6), (3, 7))


def draw_box_on_image(img: np.ndarray, corners_cam: np.ndarray, cam2img: np.ndarray,
                      colour=(255, 0, 0), thickness: int = 1) -> Optional[np.ndarray]:
    """Draw a box given its corners (8, 3) in the camera frame; skip it if behind the camera."""
    if np.any(corners_cam[:, 2] <= 0.1):
        return img
    pix = (cam2img @ corners_cam.T).T
    pix = pix[:, :2] / pix[:, 2:3]
    h, w = img.shape[:2]
    if pix[:, 0].max() < 0 or pix[:, 0].min() >= w or pix[:, 1].max() < 0 or \
            pix[:, 1].min() >= h:
        return img
    for a, b in BOX_EDGES:
        cv2.line(img, tuple(int(v) for v in np.round(pix[a])),
                 tuple(int(v) for v in np.round(pix[b])), colour, thickness, cv2.LINE_AA)
    return img


def label(img: np.ndarray, text: str) -> np.ndarray:
    """A copy of ``img`` with a small caption in its top-left corner."""
    out = img.copy()
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                cv2.LINE_AA)
    return out
