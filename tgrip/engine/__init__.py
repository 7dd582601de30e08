"""Training-loop extensions (hooks, schedulers, loops, optimizer helpers, DataLoader worker
seeding).

Importing this package also imports ``mmengine.optim`` and ``mmengine.hooks``: they register
torch's optimizers / schedulers and mmengine's hooks into the root registries, so names such as
``AdamW``, ``OneCycleLR`` or ``CheckpointHook`` resolve from the ``tgrip`` scope even when no
Runner has been built yet (the tgrip registries list this package in their ``locations``).
"""
import mmengine.hooks  # noqa: F401
import mmengine.optim  # noqa: F401

from .hooks import (BEVVisualizationHook, CheckpointGuardHook, RandomStateHook,
                    RankZeroLoggerHook, StageCheckpointHook, add_checkpoint_guard)
from .optimizers import FrozenAwareOptimWrapperConstructor
from .schedulers import ParamwiseOneCycleLR
from .worker_seeding import seed_worker_from_torch

__all__ = ['RandomStateHook', 'StageCheckpointHook', 'BEVVisualizationHook',
           'RankZeroLoggerHook', 'seed_worker_from_torch', 'CheckpointGuardHook',
           'add_checkpoint_guard', 'ParamwiseOneCycleLR', 'FrozenAwareOptimWrapperConstructor']
