"""Footprint-polygon rasterisation matching the LSS / FIERY / TGRIP ground truth (numpy + OpenCV).

Why this exact recipe (docs/authors_model.md): IoU / VPQ are only comparable with published numbers
if our masks equal the authors' masks. Their GT

1. converts each footprint corner (x, y) to continuous *raster* coordinates
   ``u = (x - x_min)/res_x``, ``v = (y - y_min)/res_y`` (:func:`~.bev_grid.metric_to_raster`),
2. **rounds** them to integers (``np.round``, half to even),
3. fills the polygon with ``cv2.fillConvexPoly`` in an image whose columns are u (x) and whose rows
   are v (y), so the image has ``W`` rows and ``H`` columns,
4. transposes that image and flips both axes, giving the final layout (row 0 = front, column 0 =
   left; :func:`raster_to_bev`).

OpenCV's fill is inclusive of the boundary, so objects come out about half a cell larger on every
side (1.32-1.37x the box area at 0.5 m), and integer pixels correspond to cell corners
(x = x_max - res (r + 1)). The fill is also not symmetric under transposition: drawing directly in
the final layout gives only ~0.996 IoU against it (§12.3), which is why step 3 draws in the
transposed image. Written by hand because no library reproduces this convention.
"""
import cv2
import numpy as np

from .bev_grid import metric_to_raster, parse_bev_grid

__all__ = ['raster_polygon_points', 'raster_to_bev', 'bev_to_raster', 'rasterize_footprints']

# Rounded coordinates are clamped to this magnitude before OpenCV (which needs int32 and does
# fixed-point arithmetic); only polygons that overlap the image are drawn, so this never changes
# a realistic box.
_COORD_LIMIT = 1 << 20


def raster_polygon_points(polygons_xy, bev_grid):
    """Metric polygons -> rounded integer raster points (OpenCV (column, row) = (u, v) order).

    Args:
        polygons_xy (array-like): (N, K, 2) metric (x, y) of N polygons with K vertices.
        bev_grid (dict | BEVGrid).

    Returns:
        np.ndarray: (N, K, 2) int32 (u, v) points.
    """
    uv = metric_to_raster(polygons_xy, bev_grid)
    if not np.all(np.isfinite(uv)):
        raise ValueError('polygon coordinates contain NaN or inf')
    return np.clip(np.round(uv), -_COORD_LIMIT, _COORD_LIMIT).astype(np.int32)


def raster_to_bev(img):
    """Drawing-image layout (..., W, H) -> final BEV layout (..., H, W): transpose + flip both axes.

    Args:
        img (np.ndarray): (..., W, H), rows = y index v, columns = x index u.

    Returns:
        np.ndarray: (..., H, W) view with ``out[r, c] = img[W-1-c, H-1-r]``.
    """
    return np.swapaxes(img, -1, -2)[..., ::-1, ::-1]


def bev_to_raster(img):
    """Inverse of :func:`raster_to_bev`: (..., H, W) -> (..., W, H)."""
    return np.swapaxes(img[..., ::-1, ::-1], -1, -2)


def rasterize_footprints(polygons_xy, bev_grid, values=None, out=None):
    """Fill N metric polygons into a BEV map, later polygons overwriting earlier ones.

    Args:
        polygons_xy (array-like): (N, K, 2) metric (x, y) vertices in the (present) ego frame, in
            cyclic order (convex, e.g. the 4 footprint corners). N may be 0.
        bev_grid (dict | BEVGrid).
        values (array-like, optional): (N,) integer value drawn for each polygon (e.g. instance
            ids). Default 1 for all (a binary mask).
        out (np.ndarray, optional): (H, W) int32 final-layout map to draw into (modified in place
            and returned); default a new zero map.

    Returns:
        np.ndarray: (H, W) int32 final-layout map. Polygons partly outside the grid are clipped.
    """
    g = parse_bev_grid(bev_grid)
    pts = np.asarray(polygons_xy, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 2:
        raise ValueError(f'polygons_xy must be (N, K, 2), got {pts.shape}')
    n = pts.shape[0]
    values = np.ones(n, dtype=np.int64) if values is None else np.asarray(values).reshape(-1)
    if values.shape[0] != n:
        raise ValueError(f'values must have one entry per polygon ({n}), got {values.shape[0]}')
    if out is None:
        out = np.zeros((g.height, g.width), dtype=np.int32)
    elif out.shape != (g.height, g.width) or out.dtype != np.int32:
        raise ValueError(f'out must be int32 of shape {(g.height, g.width)}, '
                         f'got {out.dtype} {out.shape}')
    if n == 0:
        return out
    uv = raster_polygon_points(pts, g)
    # The drawing image is a contiguous copy in raster layout (W rows (v), H columns (u)).
    raster = np.ascontiguousarray(bev_to_raster(out))
    lo = uv.min(axis=1)
    hi = uv.max(axis=1)
    inside = (hi[:, 0] >= 0) & (lo[:, 0] < g.height) & (hi[:, 1] >= 0) & (lo[:, 1] < g.width)
    for k in np.flatnonzero(inside):  # one fill per object; a loop over objects, not cells
        cv2.fillConvexPoly(raster, uv[k], int(values[k]))
    out[...] = raster_to_bev(raster)
    return out
