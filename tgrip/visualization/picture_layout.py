"""Picture layout: stacking with gaps, rows fitted to a width, a frame, GIFs (RGB uint8)."""
import os
import os.path as osp
from typing import Sequence

import cv2
import numpy as np

__all__ = ['hstack', 'vstack', 'row_width', 'fit_row', 'framed', 'write_gif']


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


def row_width(parts: Sequence[np.ndarray], height: int, gap: int) -> int:
    """Width of ``parts`` side by side, each scaled (aspect kept) to ``height``."""
    return int(round(sum(p.shape[1] * height / p.shape[0] for p in parts))) + \
        gap * (len(parts) - 1)


def fit_row(parts: Sequence[np.ndarray], width: int, gap: int, photos=frozenset()):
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


def framed(img: np.ndarray) -> np.ndarray:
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
