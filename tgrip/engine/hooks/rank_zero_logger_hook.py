"""mmengine's LoggerHook with the test-results JSON written by rank 0 only.

mmengine 0.10's ``LoggerHook.after_test_epoch`` dumps the test metrics to
``<work_dir>/<timestamp>/<timestamp>.json`` from every rank, into the same file (the ranks share
the timestamp). Under ``tools/dist_test.sh`` the writes race and the file can be left corrupt
(seen here: two ranks' objects interleaved into "...}}"). The metrics are gathered on every rank
already, so the other ranks have nothing to add; they skip the hook's test-epoch step (it does
no collective work). Everything else is mmengine's hook unchanged.
"""
from mmengine.dist import is_main_process
from mmengine.hooks import LoggerHook

from tgrip.registry import HOOKS

__all__ = ['RankZeroLoggerHook']


@HOOKS.register_module()
class RankZeroLoggerHook(LoggerHook):
    """:class:`mmengine.hooks.LoggerHook` whose ``after_test_epoch`` runs on rank 0 only."""

    def after_test_epoch(self, runner, metrics=None) -> None:
        if is_main_process():
            super().after_test_epoch(runner, metrics)
