"""Publish a stage's final weights under a fixed name, for the next stage's ``load_from``.

The paper trains in two stages: the baseline (stage 1), then TGRIP initialised from it (stage 2).
mmengine's ``load_from`` takes one path and cannot glob ``best_bev_vpq_epoch_*.pth``, so a stage-1
config ends with this hook, which writes ``<work_dir>/stage1.pth`` when training finishes, and a
stage-2 config sets ``load_from = 'work_dirs/<stage-1 config>/stage1.pth'``.
"""
import os.path as osp
from typing import Optional

from mmengine.dist import master_only
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper

from tgrip.registry import HOOKS
from tgrip.utils.checkpoint import (atomic_torch_save, check_finite_checkpoint,
                                    load_local_checkpoint)

from .checkpoint_guard_hook import IDENTITY_KEY, checkpoint_identity

__all__ = ['StageCheckpointHook']

_SOURCES = ('best', 'last')


@HOOKS.register_module()
class StageCheckpointHook(Hook):
    """After training, write the selected weights to ``<work_dir>/<filename>``.

    The file holds ``meta`` (source, epoch, iteration) and ``state_dict``: the model weights
    without the training-only parts (:data:`tgrip.models.tgrip.TRAINING_ONLY_PREFIXES`: semantic
    head, learned loss weights), no optimizer or scheduler state. So the next stage
    starts with fresh loss weights and a fresh semantic head and restarts its optimizer and
    schedule, as the authors do. It is written atomically (never half-written).

    Args:
        filename (str): name in the work dir. Default ``'stage1.pth'``.
        source (str): ``'best'`` (default): the checkpoint ``CheckpointHook(save_best=...)``
            selected (by ``bev/vpq``), or the final weights when no validation ran; ``'last'``:
            the final weights.
    """

    priority = 'LOWEST'  # after CheckpointHook has saved the last / best checkpoints

    def __init__(self, filename: str = 'stage1.pth', source: str = 'best') -> None:
        if source not in _SOURCES:
            raise ValueError(f'StageCheckpointHook: source must be one of {_SOURCES}, '
                             f'got {source!r}')
        if osp.basename(filename) != filename or not filename:
            raise ValueError(f'StageCheckpointHook: filename must be a plain file name, got '
                             f'{filename!r}')
        self.filename = filename
        self.source = source

    def _best_checkpoint(self, runner) -> Optional[str]:
        if self.source != 'best':
            return None
        path = runner.message_hub.get_info('best_ckpt')
        return path if path and osp.isfile(path) else None

    @master_only
    def after_train(self, runner) -> None:
        from tgrip.models.tgrip import TRAINING_ONLY_PREFIXES

        best = self._best_checkpoint(runner)
        if best is not None:
            state = load_local_checkpoint(best, map_location='cpu')['state_dict']
            origin = best
        else:
            model = runner.model.module if is_model_wrapper(runner.model) else runner.model
            state = model.state_dict()
            origin = f'the final weights (epoch {runner.epoch}, iter {runner.iter})'
        state = {k[len('module.'):] if k.startswith('module.') else k: v.detach().cpu()
                 for k, v in state.items()}
        kept = {k: v for k, v in state.items() if not k.startswith(TRAINING_ONLY_PREFIXES)}
        out = osp.join(runner.work_dir, self.filename)
        # the grid (and teacher) recorded as in every checkpoint, checked by the next stage
        meta = dict(stage_source=origin, epoch=runner.epoch, iter=runner.iter,
                    experiment_name=runner.experiment_name)
        meta[IDENTITY_KEY] = checkpoint_identity(runner.model, runner.cfg)
        check_finite_checkpoint(dict(state_dict=kept), out)
        atomic_torch_save(dict(meta=meta, state_dict=kept), out)
        runner.logger.info(f'StageCheckpointHook: wrote {out} from {origin} ({len(kept)} '
                           f'tensors; left out {len(state) - len(kept)} training-only ones)')
