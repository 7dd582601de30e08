"""Which camera sees a vehicle best, its 2D box, and the square crop handed to a teacher.

Hand-written from the authors' rule (docs/authors_model.md §4; numpy / PIL only):

- the 8 corners of the annotated 3D box are moved global -> ego(camera timestamp) -> camera and
  projected with the intrinsics;
- a box is *visible* in a camera if at least one corner lies strictly inside the image with
  depth > ``min_corner_depth`` (1 m) and all corners are in front (depth > ``min_depth``, 0.1 m),
  the devkit's ``BoxVisibility.ANY``;
- its 2D box is the min / max of the projected corners clipped to the image;
- the *best* camera is the one with the largest clipped 2D box area w * h (like the authors, the
  size of the box decides, not the visible pixels; they compare max(w, h)^2, the area after
  their square stretch, which can prefer a thin sliver; ties go to the first camera of the
  infos' order);
- the crop is the clipped box rounded outwards to whole pixels, made square either by padding
  (``'pad'``, default: the crop centred on a square of side max(w, h) filled with the teacher's
  mean colour, so the object keeps its aspect ratio) or by stretching (``'stretch'``, the
  authors: resized to max(w, h) x max(w, h), which distorts it).

Annotations kept: category in ``categories`` and visibility token >= ``min_visibility``. Those
kept but not encoded are *excluded* with a reason: ``'visibility'`` (token below the threshold),
``'no_camera'`` (visible in no camera), ``'empty_crop'`` (its clipped box has no whole pixel).
"""
from typing import List, Optional, Sequence, Tuple

import numpy as np

from tgrip.structures.nuscenes_constants import VEHICLE_CATEGORIES
from tgrip.geometry import inverse_rigid, quaternion_to_rotation

__all__ = ['box_corners', 'project_boxes', 'plan_sample', 'square_crop', 'CROP_MODES',
           'EXCLUSION_REASONS', 'VEHICLE_CATEGORIES']

CROP_MODES = ('pad', 'stretch')
EXCLUSION_REASONS = ('visibility', 'no_camera', 'empty_crop')

# Corner signs in the box frame (x along the length, y along the width, z up).
_CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)],
                         dtype=np.float64)


def box_corners(translation, size_wlh, rotation_wxyz) -> np.ndarray:
    """The 8 corners of N boxes in their frame (global for infos annotations).

    Args:
        translation: (N, 3) centres. size_wlh: (N, 3) (w, l, h). rotation_wxyz: (N, 4).

    Returns:
        np.ndarray: (N, 8, 3) float64.
    """
    centers = np.asarray(translation, dtype=np.float64).reshape(-1, 3)
    sizes = np.asarray(size_wlh, dtype=np.float64).reshape(-1, 3)
    rot = quaternion_to_rotation(np.asarray(rotation_wxyz, dtype=np.float64).reshape(-1, 4))
    half_lwh = sizes[:, [1, 0, 2]] / 2.0
    local = _CORNER_SIGNS[None] * half_lwh[:, None, :]
    return np.einsum('nij,nkj->nki', rot, local) + centers[:, None, :]


def project_boxes(corners_global, cam: dict, min_depth: float = 0.1,
                  min_corner_depth: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Visibility and clipped 2D boxes of N boxes in one camera.

    Args:
        corners_global: (N, 8, 3) global corners.
        cam (dict): an infos camera entry (``cam2ego``, ``cam2img``, ``ego2global``, ``width``,
            ``height``).

    Returns:
        (visible (N,) bool, boxes (N, 4) float64 x0, y0, x1, y1 clipped to [0, W] x [0, H]).
    """
    width, height = float(cam['width']), float(cam['height'])
    global2cam = inverse_rigid(np.asarray(cam['cam2ego'], np.float64)) @ inverse_rigid(
        np.asarray(cam['ego2global'], np.float64))
    pts = corners_global @ global2cam[:3, :3].T + global2cam[:3, 3]
    depth = pts[..., 2]
    uvw = pts @ np.asarray(cam['cam2img'], np.float64)[:3, :3].T
    with np.errstate(divide='ignore', invalid='ignore'):
        uv = uvw[..., :2] / uvw[..., 2:3]
    inside = ((uv[..., 0] > 0) & (uv[..., 0] < width) & (uv[..., 1] > 0) & (uv[..., 1] < height)
              & (depth > min_corner_depth))
    visible = inside.any(axis=1) & (depth > min_depth).all(axis=1)
    boxes = np.zeros((len(pts), 4))
    if visible.any():
        v = uv[visible]
        boxes[visible, 0] = np.clip(v[..., 0].min(1), 0, width)
        boxes[visible, 1] = np.clip(v[..., 1].min(1), 0, height)
        boxes[visible, 2] = np.clip(v[..., 0].max(1), 0, width)
        boxes[visible, 3] = np.clip(v[..., 1].max(1), 0, height)
    return visible, boxes


def _pixel_box(box, width: int, height: int) -> Tuple[int, int, int, int]:
    x0, y0, x1, y1 = box
    return (max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0),
            min(int(np.ceil(x1)), int(width)), min(int(np.ceil(y1)), int(height)))


def plan_sample(info: dict,
                categories: Sequence[str] = VEHICLE_CATEGORIES,
                min_visibility: int = 2,
                needs_crops: bool = True,
                cam_order: Optional[Sequence[str]] = None,
                min_depth: float = 0.1,
                min_corner_depth: float = 1.0) -> Tuple[List[dict], List[dict]]:
    """What to encode for one sample: rows (annotation order) and exclusions.

    Args:
        info (dict): a sample_info of the infos file (``token``, ``cams``, ``anns``).
        categories: kept categories (exact names).
        min_visibility (int): visibility token threshold (1..4).
        needs_crops (bool): False for teachers that use no image (every kept annotation becomes a
            row without camera).
        cam_order: camera order for ties (default: the infos' ``cams`` order).

    Returns:
        rows: dicts ``ann_token``, ``category``, ``cam`` (None if no crops), ``box`` (integer
        x0, y0, x1, y1 or None), ``area`` (clipped 2D box area in pixels, 0 if no crops);
        excluded: dicts ``ann_token``, ``category``, ``reason``.
    """
    keep = frozenset(categories)
    anns = [a for a in info.get('anns', ()) if a.get('category') in keep]
    rows, excluded = [], []
    visible_anns = []
    for ann in anns:
        vis = ann.get('visibility')
        if vis is None or int(vis) < min_visibility:
            excluded.append(dict(ann_token=ann['token'], category=ann['category'],
                                 reason='visibility'))
        else:
            visible_anns.append(ann)
    if not needs_crops:
        rows = [dict(ann_token=a['token'], category=a['category'], cam=None, box=None, area=0.0)
                for a in visible_anns]
        return rows, excluded
    if not visible_anns:
        return rows, excluded
    cams = info['cams']
    names = list(cam_order) if cam_order is not None else list(cams)
    corners = box_corners([a['translation'] for a in visible_anns],
                          [a['size'] for a in visible_anns],
                          [a['rotation'] for a in visible_anns])
    n = len(visible_anns)
    best_area = np.full(n, -1.0)
    best_cam = np.full(n, -1, dtype=np.int64)
    best_box = np.zeros((n, 4))
    for ci, name in enumerate(names):
        visible, boxes = project_boxes(corners, cams[name], min_depth, min_corner_depth)
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        better = visible & (area > best_area)  # strict: ties keep the earlier camera
        best_area[better] = area[better]
        best_cam[better] = ci
        best_box[better] = boxes[better]
    for k, ann in enumerate(visible_anns):
        if best_cam[k] < 0:
            excluded.append(dict(ann_token=ann['token'], category=ann['category'],
                                 reason='no_camera'))
            continue
        cam = cams[names[best_cam[k]]]
        box = _pixel_box(best_box[k], cam['width'], cam['height'])
        if box[2] <= box[0] or box[3] <= box[1]:
            excluded.append(dict(ann_token=ann['token'], category=ann['category'],
                                 reason='empty_crop'))
            continue
        rows.append(dict(ann_token=ann['token'], category=ann['category'],
                         cam=names[best_cam[k]], box=box, area=float(best_area[k])))
    return rows, excluded


def square_crop(image, box: Sequence[int], mode: str = 'pad', fill=(0, 0, 0)):
    """Cut ``box`` (integer x0, y0, x1, y1) out of a PIL image and make it square.

    Args:
        image (PIL.Image.Image): RGB image.
        box: integer pixel box inside the image.
        mode (str): ``'pad'`` (centred on a max(w, h) square of ``fill``) or ``'stretch'``
            (resized to max(w, h) square, bicubic).
        fill: RGB padding colour.

    Returns:
        PIL.Image.Image: square RGB crop of side max(w, h).
    """
    from PIL import Image
    if mode not in CROP_MODES:
        raise ValueError(f'crop mode must be one of {CROP_MODES}, got {mode!r}')
    x0, y0, x1, y1 = (int(v) for v in box)
    crop = image.crop((x0, y0, x1, y1))
    w, h = x1 - x0, y1 - y0
    side = max(w, h)
    if w == h:
        return crop
    if mode == 'stretch':
        return crop.resize((side, side), Image.BICUBIC)
    out = Image.new('RGB', (side, side), tuple(int(c) for c in fill))
    out.paste(crop, ((side - w) // 2, (side - h) // 2))
    return out
