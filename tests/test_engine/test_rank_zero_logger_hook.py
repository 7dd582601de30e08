"""RankZeroLoggerHook: only rank 0 writes the test-results JSON (mmengine's hook writes it from
every rank into one file; tests/test_engine/test_dist_train.py parses the 2-rank file)."""
from unittest import mock

from mmengine.hooks import LoggerHook

from tgrip.engine.hooks import rank_zero_logger_hook
from tgrip.registry import HOOKS


def test_only_rank_zero_runs_the_test_epoch_step(monkeypatch):
    hook = HOOKS.build(dict(type='RankZeroLoggerHook', interval=5))
    assert isinstance(hook, LoggerHook) and hook.interval == 5
    calls = []
    monkeypatch.setattr(LoggerHook, 'after_test_epoch',
                        lambda self, runner, metrics=None: calls.append((runner, metrics)))
    runner = mock.MagicMock()
    monkeypatch.setattr(rank_zero_logger_hook, 'is_main_process', lambda: False)
    hook.after_test_epoch(runner, {'bev/vpq': 0.5})
    assert calls == [] and runner.mock_calls == []  # rank 1: nothing written, nothing read
    monkeypatch.setattr(rank_zero_logger_hook, 'is_main_process', lambda: True)
    hook.after_test_epoch(runner, {'bev/vpq': 0.5})
    assert calls == [(runner, {'bev/vpq': 0.5})]
