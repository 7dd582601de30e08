"""Late binding of the BEV range in configs.

A range is two top-level variables, ``bev_grid`` (``dict(xbound, ybound)``) and ``nms_kernel``
(the centre-NMS window of the post-processing), set once per range in
``configs/_base_/ranges/{long,short}.py``. The files that use them (the dataset base, the model
base, the stage-2 recipe) do not depend on the range, so they mark the consumers with ``None``
instead of copying the values: mmengine resolves ``_base_.x`` when a file is read, and a copy
made in a base file would not follow a child that picks another range. Every tool fills the
markers after ``--cfg-options`` are merged:

- every ``bev_grid=None`` in the config tree (``model.bev_grid``, each dataset's ``bev_grid``)
  <- the top-level ``bev_grid``;
- every ``nms_kernel=None`` (``model.postprocess.nms_kernel``) <- the top-level ``nms_kernel``;
  without one it stays None, which the post-processing reads as "derive from the grid extent".

Values a config sets explicitly are kept, so ``--cfg-options bev_grid.xbound=...`` changes the
range everywhere at once.
"""
from typing import Iterator, Tuple

__all__ = ['resolve_grid_refs']

GRID_KEYS = ('bev_grid', 'nms_kernel')


def _markers(node, path: str = '') -> Iterator[Tuple[dict, str, str]]:
    """``(parent dict, key, dotted path)`` of every ``bev_grid`` / ``nms_kernel`` set to None."""
    if isinstance(node, dict):
        for key, value in node.items():
            where = f'{path}.{key}' if path else str(key)
            if key in GRID_KEYS and value is None:
                yield node, key, where
            else:
                yield from _markers(value, where)
    elif isinstance(node, (list, tuple)):
        for i, value in enumerate(node):
            yield from _markers(value, f'{path}.{i}')


def resolve_grid_refs(cfg):
    """Fill the ``bev_grid`` / ``nms_kernel`` markers of ``cfg`` (an mmengine Config) in place
    from its top-level variables; returns ``cfg``.

    Raises:
        KeyError: a ``bev_grid`` marker and no top-level ``bev_grid`` (names the key and the
            range files to add to ``_base_``).
    """
    top = {key: cfg.get(key) for key in GRID_KEYS}
    branches = {k: cfg[k] for k in cfg.keys() if k not in GRID_KEYS}
    for parent, key, where in list(_markers(branches)):
        value = top[key]
        if value is None:
            if key == 'bev_grid':
                raise KeyError(f'{where} is not set and the config has no top-level bev_grid '
                               '(add a range to _base_: configs/_base_/ranges/long.py or '
                               'short.py, or set bev_grid = dict(xbound=..., ybound=...))')
            continue  # nms_kernel: None = derived from the grid extent
        parent[key] = value.to_dict() if hasattr(value, 'to_dict') else value
    return cfg
