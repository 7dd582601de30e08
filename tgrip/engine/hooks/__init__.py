from .bev_visualization_hook import BEVVisualizationHook
from .checkpoint_guard_hook import CheckpointGuardHook, add_checkpoint_guard
from .random_state_hook import RandomStateHook
from .rank_zero_logger_hook import RankZeroLoggerHook
from .stage_checkpoint_hook import StageCheckpointHook

__all__ = ['StageCheckpointHook', 'RandomStateHook', 'BEVVisualizationHook', 'RankZeroLoggerHook',
           'CheckpointGuardHook', 'add_checkpoint_guard']
