"""The BEV grid: size, resolution and metres <-> cell coordinates (pure numpy).

A ``bev_grid`` dict is ``dict(xbound=(x_min, x_max, res_x), ybound=(y_min, y_max, res_y))`` in
the present ego frame (x forward, y left, z up), e.g. the long range ``xbound=(-50, 50, 0.5)`` or
the short range ``xbound=(-15, 15, 0.15)``. The grid is 2-D: the heights the BEV encoder samples
are its own ``pillar_heights``.

Final layout: ``H = (x_max - x_min) / res_x`` rows, ``W = (y_max - y_min) / res_y``
columns; row 0 = front (+x), column 0 = left (+y). Cell (r, c) *samples* the metric point

    x = x_max - res_x * (r + 1),    y = y_max - res_y * (c + 1)

i.e. cell *corners*, not centres (long range: x = 49.5 - 0.5 r, so the ego origin is cell (99, 99)).
This is the LSS / FIERY / TGRIP ground-truth convention (docs/authors_model.md §1); the model puts
its BEV reference points on these same sample points (:func:`bev_sample_points`).

"Continuous cell coordinates" (row, col) are the real-valued version of (r, c) above, so a metric
point maps to ``row = (x_max - x) / res_x - 1``, ``col = (y_max - y) / res_y - 1``.

The rasteriser draws in an intermediate "raster" image (x -> column u, y -> row v) with
``u = (x - x_min) / res_x``, ``v = (y - y_min) / res_y`` and then transposes and flips both axes
(``row = H - 1 - u``, ``col = W - 1 - v``), see :mod:`tgrip.geometry.rasterize`.
"""
from typing import NamedTuple

import numpy as np

__all__ = [
    'BEVGrid', 'parse_bev_grid', 'bev_grid_size', 'bev_grid_resolution', 'metric_to_cell',
    'cell_to_metric', 'metric_to_raster', 'bev_sample_points'
]


class BEVGrid(NamedTuple):
    """A validated BEV grid. ``height`` counts rows (along x), ``width`` columns (along y)."""
    x_min: float
    x_max: float
    res_x: float
    y_min: float
    y_max: float
    res_y: float
    height: int
    width: int


def _parse_bound(bev_grid, key):
    bound = bev_grid.get(key)
    if bound is None:
        raise ValueError(f"bev_grid needs '{key}' = (min, max, resolution), got {bev_grid!r}")
    try:
        lo, hi, res = (float(v) for v in bound)
    except (TypeError, ValueError):
        raise ValueError(
            f"bev_grid['{key}'] must be 3 numbers (min, max, resolution), got {bound!r}") from None
    if not all(np.isfinite([lo, hi, res])):
        raise ValueError(f"bev_grid['{key}'] must be finite, got {bound!r}")
    if res <= 0:
        raise ValueError(f"bev_grid['{key}'] resolution must be > 0, got {res}")
    if hi <= lo:
        raise ValueError(f"bev_grid['{key}'] needs min < max, got {bound!r}")
    n_float = (hi - lo) / res
    n = int(round(n_float))
    # (15 - -15) / 0.15 = 200.00000000000003: tolerate float noise, not a fractional cell.
    if n < 1 or abs(n_float - n) > 1e-6 * max(1.0, n):
        raise ValueError(f"bev_grid['{key}']: (max - min) / resolution = {n_float} is not a "
                         f'positive whole number of cells ({bound!r})')
    return lo, hi, res, n


def parse_bev_grid(bev_grid):
    """Validate a ``bev_grid`` dict and return a :class:`BEVGrid`.

    Args:
        bev_grid (dict | BEVGrid): with ``xbound`` and ``ybound`` (other keys are not read).

    Raises:
        ValueError: missing bound, non-numeric, non-positive resolution, max <= min, or a span that
            is not a whole number of cells.
    """
    if isinstance(bev_grid, BEVGrid):
        return bev_grid
    if not isinstance(bev_grid, dict):
        raise ValueError(f'bev_grid must be a dict with xbound/ybound, got {type(bev_grid)}')
    x_min, x_max, res_x, h = _parse_bound(bev_grid, 'xbound')
    y_min, y_max, res_y, w = _parse_bound(bev_grid, 'ybound')
    return BEVGrid(x_min, x_max, res_x, y_min, y_max, res_y, h, w)


def bev_grid_size(bev_grid):
    """Return ``(H, W)``: rows along x (front -> back), columns along y (left -> right)."""
    g = parse_bev_grid(bev_grid)
    return g.height, g.width


def bev_grid_resolution(bev_grid):
    """Return ``(res_x, res_y)`` in metres per cell (row step, column step)."""
    g = parse_bev_grid(bev_grid)
    return g.res_x, g.res_y


def metric_to_cell(xy, bev_grid):
    """Metric ego points -> continuous final-layout cell coordinates.

    Args:
        xy (array-like): (..., 2) (x, y) in metres (extra trailing coordinates are not allowed).
        bev_grid (dict | BEVGrid).

    Returns:
        np.ndarray: (..., 2) float64 (row, col); row = (x_max - x)/res_x - 1,
        col = (y_max - y)/res_y - 1. Integer values are the cells' sample points.
    """
    g = parse_bev_grid(bev_grid)
    xy = np.asarray(xy, dtype=np.float64)
    row = (g.x_max - xy[..., 0]) / g.res_x - 1.0
    col = (g.y_max - xy[..., 1]) / g.res_y - 1.0
    return np.stack([row, col], axis=-1)


def cell_to_metric(rc, bev_grid):
    """Continuous final-layout cell coordinates -> metric ego points (inverse of
    :func:`metric_to_cell`).

    Args:
        rc (array-like): (..., 2) (row, col).
        bev_grid (dict | BEVGrid).

    Returns:
        np.ndarray: (..., 2) float64 (x, y) in metres.
    """
    g = parse_bev_grid(bev_grid)
    rc = np.asarray(rc, dtype=np.float64)
    x = g.x_max - g.res_x * (rc[..., 0] + 1.0)
    y = g.y_max - g.res_y * (rc[..., 1] + 1.0)
    return np.stack([x, y], axis=-1)


def metric_to_raster(xy, bev_grid):
    """Metric ego points -> continuous coordinates of the intermediate drawing image.

    Args:
        xy (array-like): (..., 2) (x, y) in metres.
        bev_grid (dict | BEVGrid).

    Returns:
        np.ndarray: (..., 2) float64 (u, v) = ((x - x_min)/res_x, (y - y_min)/res_y), i.e. OpenCV
        point order (column, row) of an image with ``W`` rows and ``H`` columns.
    """
    g = parse_bev_grid(bev_grid)
    xy = np.asarray(xy, dtype=np.float64)
    u = (xy[..., 0] - g.x_min) / g.res_x
    v = (xy[..., 1] - g.y_min) / g.res_y
    return np.stack([u, v], axis=-1)


def bev_sample_points(bev_grid):
    """Metric (x, y) sampled by every cell of the final layout.

    Args:
        bev_grid (dict | BEVGrid).

    Returns:
        np.ndarray: (H, W, 2) float64; ``[r, c] = (x_max - res_x (r + 1), y_max - res_y (c + 1))``.
    """
    g = parse_bev_grid(bev_grid)
    rows, cols = np.meshgrid(np.arange(g.height, dtype=np.float64),
                             np.arange(g.width, dtype=np.float64), indexing='ij')
    return cell_to_metric(np.stack([rows, cols], axis=-1), g)
