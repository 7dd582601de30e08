from .checkpoint import (CheckpointError, CheckpointMismatchError, CheckpointReadError,
                         UnsafeCheckpointError, load_local_checkpoint, register_checkpoint_io,
                         safe_torch_load)
from .config_loading import load_config, resolve_config_refs
from .dist_env import init_distributed, setup_cpu_distributed, teardown_distributed
from .grid_refs import resolve_grid_refs
from .semantic_refs import resolve_semantic_refs
from .setup_env import register_all_modules

__all__ = ['register_all_modules', 'register_checkpoint_io', 'load_local_checkpoint',
           'setup_cpu_distributed', 'teardown_distributed', 'resolve_semantic_refs',
           'resolve_grid_refs', 'resolve_config_refs',
           'load_config', 'init_distributed', 'safe_torch_load', 'CheckpointError',
           'UnsafeCheckpointError', 'CheckpointReadError', 'CheckpointMismatchError']
