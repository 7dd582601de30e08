"""Checkpoints carry their BEV grid and teacher; a load that does not fit the model is refused.

Without this, ``tools/test.py`` / ``load_from`` with another model's weights (a torchvision state
dict, an empty one) scored a randomly initialised model with exit 0, and a checkpoint trained on
one grid was evaluated on a config of another (same tensor shapes: 80 x 80 cells of 0.5 m or of
1 m) without a word. The tools add this hook to every run (:func:`add_checkpoint_guard`).
"""
from typing import Optional

from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper

from tgrip.registry import HOOKS
from tgrip.utils.checkpoint.atomic_local_backend import BACKEND_NAME
from tgrip.utils.checkpoint import (CheckpointMismatchError, check_finite_checkpoint,
                                    check_state_dict_coverage, to_safe_checkpoint)

__all__ = ['CheckpointGuardHook', 'checkpoint_identity', 'check_checkpoint_identity',
           'add_checkpoint_guard', 'IDENTITY_KEY']

IDENTITY_KEY = 'tgrip'  # checkpoint['meta'][IDENTITY_KEY]


def _plain_grid(grid) -> Optional[dict]:
    if grid is None:
        return None
    return {k: [float(x) for x in grid[k]] for k in sorted(grid)}


def checkpoint_identity(model, cfg=None) -> dict:
    """What a checkpoint of ``model`` records: ``bev_grid`` (``model.bev_grid`` as plain floats,
    None for a model without one), ``teacher`` and ``embed_dim`` (the identity of the config's
    ``semantic_teacher`` when the model has a semantic head, else None)."""
    model = model.module if is_model_wrapper(model) else model
    teacher = embed_dim = None
    teacher_cfg = cfg.get('semantic_teacher') if cfg is not None else None
    if getattr(model, 'semantic_head', None) is not None and teacher_cfg is not None:
        from tgrip.teachers.base_teacher import describe_teacher
        plain = teacher_cfg.to_dict() if hasattr(teacher_cfg, 'to_dict') else dict(teacher_cfg)
        desc = describe_teacher(plain)
        teacher, embed_dim = desc['identity'], int(desc['embed_dim'])
    return dict(bev_grid=_plain_grid(getattr(model, 'bev_grid', None)), teacher=teacher,
                embed_dim=embed_dim)


def _same_grid(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        len(a[k]) == len(b[k]) and all(abs(x - y) <= 1e-6 for x, y in zip(a[k], b[k])) for k in a)


def check_checkpoint_identity(recorded: Optional[dict], expected: dict, filename: str) -> None:
    """Raise :class:`CheckpointMismatchError` naming both values when the checkpoint's grid or
    teacher differs from the config's. A side that records no teacher (stage 1, the baseline)
    is compatible with any teacher: no semantic-head weights come from or go to it."""
    if not recorded:
        return
    grid, want = recorded.get('bev_grid'), expected.get('bev_grid')
    if grid is not None and want is not None and not _same_grid(grid, want):
        raise CheckpointMismatchError(
            f'checkpoint "{filename}" was trained on the BEV grid {grid}, but the config\'s '
            f'model.bev_grid is {want}. Use a config of the checkpoint\'s grid.')
    for key in ('teacher', 'embed_dim'):
        have, want = recorded.get(key), expected.get(key)
        if have is not None and want is not None and have != want:
            raise CheckpointMismatchError(
                f'checkpoint "{filename}" was trained with the semantic teacher {key} '
                f'{have!r}, but the config\'s semantic_teacher gives {want!r}. Use the config of '
                'the checkpoint\'s teacher.')


@HOOKS.register_module()
class CheckpointGuardHook(Hook):
    """Record the grid / teacher in every checkpoint; check coverage and identity on load.

    On ``before_save_checkpoint`` it refuses a checkpoint with NaN / inf weights or optimizer
    state (:class:`~tgrip.utils.checkpoint.NonFiniteCheckpointError`: nothing is written), puts
    it in the form a weights-only load reads (:func:`~tgrip.utils.checkpoint.to_safe_checkpoint`)
    and writes :func:`checkpoint_identity` to ``checkpoint['meta']['tgrip']``. On ``after_load_checkpoint`` (mmengine calls it for
    ``load_from`` and ``--resume`` before the weights go into the model) it refuses, with
    :class:`~tgrip.utils.checkpoint.CheckpointMismatchError`:

    - another BEV grid or teacher than the config's (:func:`check_checkpoint_identity`). A
      checkpoint without the record (foreign, or older) is only logged.
    - a state dict that does not cover the model (:func:`check_state_dict_coverage`). Tolerated
      for ``load_from``: keys of the training-only parts (``TRAINING_ONLY_PREFIXES`` of
      ``tgrip.models.tgrip``: semantic head, loss modules, learned loss weights) missing or
      unexpected, and the keys a partial checkpoint declares it leaves to their initialisation
      (``meta['fresh_keys']``, written by ``tools/model_converters/tgrip_official_to_mmengine.py
      --target default``); for ``--resume`` nothing may be missing or unexpected. Missing /
      unexpected keys are logged either way.
    """

    priority = 'VERY_HIGH'

    def before_save_checkpoint(self, runner, checkpoint: dict) -> None:
        meta = checkpoint.get('meta') or {}
        check_finite_checkpoint(checkpoint, f'of epoch {meta.get("epoch", "?")}, iteration '
                                f'{meta.get("iter", "?")}')
        checkpoint.update(to_safe_checkpoint(checkpoint))  # readable weights-only
        checkpoint.setdefault('meta', {})[IDENTITY_KEY] = checkpoint_identity(runner.model,
                                                                              runner.cfg)

    def after_load_checkpoint(self, runner, checkpoint: dict) -> None:
        from tgrip.models.tgrip import TRAINING_ONLY_PREFIXES
        filename = str(getattr(runner, '_load_from', None) or '<checkpoint>')
        resume = bool(getattr(runner, '_resume', False))
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        state = checkpoint.get('state_dict', checkpoint) if isinstance(checkpoint, dict) \
            else checkpoint
        meta = checkpoint.get('meta') if isinstance(checkpoint, dict) else None
        recorded = meta.get(IDENTITY_KEY) if isinstance(meta, dict) else None
        if recorded is None:
            runner.logger.warning(f'checkpoint "{filename}" records no BEV grid / teacher (not '
                                  'written by this version of tgrip); they cannot be checked')
        check_checkpoint_identity(recorded, checkpoint_identity(model, runner.cfg), filename)
        tolerated = ()
        if not resume:
            fresh = meta.get('fresh_keys') if isinstance(meta, dict) else None
            tolerated = tuple(TRAINING_ONLY_PREFIXES) + tuple(fresh or ())
        check_state_dict_coverage(model, state, filename, tolerated_prefixes=tolerated,
                                  log=runner.logger.warning)


def add_checkpoint_guard(cfg) -> None:
    """Put :class:`CheckpointGuardHook` into ``cfg.default_hooks`` (key ``checkpoint_guard``)
    unless the config sets that key (``None`` switches it off), and let the checkpoint hook
    write through the atomic local backend unless it names a backend of its own."""
    hooks = cfg.get('default_hooks')
    if hooks is None:
        cfg.default_hooks = hooks = dict()
    if 'checkpoint_guard' not in hooks:
        hooks['checkpoint_guard'] = dict(type='CheckpointGuardHook')
    checkpoint = hooks.get('checkpoint')
    if checkpoint is not None and not checkpoint.get('backend_args') and \
            not checkpoint.get('file_client_args') and '://' not in str(
                checkpoint.get('out_dir') or ''):
        checkpoint['backend_args'] = dict(backend=BACKEND_NAME)
