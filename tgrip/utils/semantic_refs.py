"""Late binding of the semantic teacher in configs.

A config names its teacher once, in the top-level variables ``semantic_teacher`` (a TEACHERS
config) and ``semantic_cache`` (``root``, ``dtype``). mmengine resolves ``_base_.x`` references
when a file is read, so a child config or ``--cfg-options semantic_teacher.model_name=...`` that
re-binds the teacher would not reach copies made in a base file. Configs therefore leave three
fields unset and every tool fills them from the top level after ``--cfg-options`` are merged:

- ``model.semantic_head.out_channels`` <- the embedding width the teacher's ``describe()`` gives
  (from its config alone: no weights are loaded), so teacher configs do not state it;
- in every ``LoadSemanticTargets`` step (any pipeline) and every ``BEVSemanticMetric`` entry
  (any evaluator): ``teacher`` <- ``semantic_teacher``, ``cache_root`` <-
  ``semantic_cache['root']``, ``embed_dim`` <- the head's width;
- a ``BEVSemanticMetric`` entry with ``threshold=None``: ``threshold`` <- the top-level
  ``semantic_iou_threshold`` (a teacher config states it: prompt cosines depend on the teacher).

Values a config sets explicitly are kept. A teacher is swapped by config alone: a child that
re-binds ``semantic_teacher`` (``_base_ = [stage-2 recipe, teacher]``, see configs/ablations/),
or ``--cfg-options semantic_teacher.model_name=ViT-L-14 semantic_cache.root=...`` on any tool.
Hand-written: mmengine has no late-bound variables in its (non-lazy) config files.
"""
from typing import Iterator

from .teacher_identity import describe_teacher

__all__ = ['resolve_semantic_refs', 'SEMANTIC_TARGET_TYPES', 'SEMANTIC_REF_TYPES']

SEMANTIC_TARGET_TYPES = ('LoadSemanticTargets', 'tgrip.LoadSemanticTargets')
# every config entry that reads the teacher's cache: the transform and the semantic metric
METRIC_TYPES = ('BEVSemanticMetric', 'tgrip.BEVSemanticMetric')
SEMANTIC_REF_TYPES = SEMANTIC_TARGET_TYPES + METRIC_TYPES


def _plain(value):
    return value.to_dict() if hasattr(value, 'to_dict') else dict(value)


def _semantic_steps(node) -> Iterator[dict]:
    """Every dict in the config tree whose ``type`` reads the semantic cache."""
    if isinstance(node, dict):
        if node.get('type') in SEMANTIC_REF_TYPES:
            yield node
        for value in node.values():
            yield from _semantic_steps(value)
    elif isinstance(node, (list, tuple)):
        for value in node:
            yield from _semantic_steps(value)


def _teacher_width(teacher) -> int:
    """The embedding width the teacher config describes (no weights are loaded)."""
    return int(describe_teacher(_plain(teacher))['embed_dim'])


def resolve_semantic_refs(cfg):
    """Fill the unset teacher fields of ``cfg`` (an mmengine Config) in place; returns ``cfg``.

    Raises:
        KeyError: a field is unset and the top-level variable it comes from is missing (the
            message names both).
    """
    teacher = cfg.get('semantic_teacher')
    cache = cfg.get('semantic_cache')
    model = cfg.get('model') or {}
    head = model.get('semantic_head') if isinstance(model, dict) else None
    if head is not None and head.get('out_channels') is None:
        if teacher is None:
            raise KeyError('model.semantic_head.out_channels is not set and the config has no '
                           'semantic_teacher to take the width from (add a teacher config, e.g. '
                           'configs/_base_/teachers/clip_b16.py, to _base_)')
        head['out_channels'] = _teacher_width(teacher)
    width = head.get('out_channels') if head is not None else None
    for step in _semantic_steps({k: cfg[k] for k in cfg.keys()}):
        if step.get('teacher') is None:
            if teacher is None:
                raise KeyError(f'{step["type"]}.teacher is not set and the config has no '
                               'semantic_teacher')
            step['teacher'] = _plain(teacher)
        if step.get('cache_root') is None:
            if cache is None or not cache.get('root'):
                raise KeyError(f'{step["type"]}.cache_root is not set and the config has no '
                               'semantic_cache.root')
            step['cache_root'] = cache['root']
        if step.get('embed_dim') is None:
            step['embed_dim'] = width if width is not None else _teacher_width(step['teacher'])
        if step['type'] in METRIC_TYPES and 'threshold' in step and step['threshold'] is None:
            if cfg.get('semantic_iou_threshold') is None:
                raise KeyError(f'{step["type"]}.threshold is not set and the config has no '
                               'semantic_iou_threshold (the teacher configs in '
                               'configs/_base_/teachers/ state one)')
            step['threshold'] = float(cfg['semantic_iou_threshold'])
    return cfg
