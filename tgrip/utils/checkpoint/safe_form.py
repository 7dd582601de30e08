"""The form of an mmengine checkpoint that a weights-only load reads, and back.

Two parts of an mmengine checkpoint would need ``builtins.getattr``, which no allowlist may hold
(it reaches any attribute of anything): the message hub's ``HistoryBuffer`` objects (their pickle
carries ``getattr(HistoryBuffer, 'min')`` ... and their ``__setstate__`` rewrites a class-level
table) and the param schedulers' ``anneal_func`` (``getattr(OneCycleParamScheduler,
'_annealing_cos')``). So :func:`to_safe_checkpoint` writes them as plain data (a history
buffer as its arrays; no function objects: a resumed scheduler keeps the function its config
built), and :func:`restore_mmengine_state` rebuilds real ``HistoryBuffer`` objects after a load.
Files written before this (with those globals) still load: the two class names resolve to inert
stand-ins, and ``getattr`` to a function that accepts exactly those lookups and returns a marker
that is then dropped (:mod:`tgrip.utils.allowlist`).
"""
from typing import Any, List

import numpy as np
import torch

from ..allowlist import Dropped, LegacyHistoryBuffer

__all__ = ['to_safe_checkpoint', 'restore_mmengine_state']

_BUFFER_MARK = '__tgrip_history_buffer__'


def _buffer_to_plain(buf) -> dict:
    return {_BUFFER_MARK: 1, 'log_history': np.asarray(buf._log_history),
            'count_history': np.asarray(buf._count_history), 'max_length': int(buf.max_length)}


def _plain_to_buffer(value):
    from mmengine.logging import HistoryBuffer
    if isinstance(value, dict) and value.get(_BUFFER_MARK):
        return HistoryBuffer(value['log_history'], value['count_history'], value['max_length'])
    if isinstance(value, LegacyHistoryBuffer):
        state = vars(value)
        return HistoryBuffer(state.get('_log_history', []), state.get('_count_history', []),
                             state.get('max_length', 1000000))
    return value


def _scheduler_states(ckpt: dict) -> List[dict]:
    states = ckpt.get('param_schedulers')
    if isinstance(states, dict):  # one list per optimizer
        return [s for group in states.values() for s in group if isinstance(s, dict)]
    return [s for s in (states or []) if isinstance(s, dict)]


def to_safe_checkpoint(checkpoint: dict) -> dict:
    """A shallow copy of an mmengine checkpoint that a weights-only load can read: history
    buffers as plain arrays, no function objects in the scheduler states."""
    from mmengine.logging import HistoryBuffer
    if not isinstance(checkpoint, dict):
        return checkpoint
    out = dict(checkpoint)
    hub = out.get('message_hub')
    if isinstance(hub, dict) and isinstance(hub.get('log_scalars'), dict):
        hub = dict(hub)
        hub['log_scalars'] = type(hub['log_scalars'])(
            (k, _buffer_to_plain(v) if isinstance(v, HistoryBuffer) else v)
            for k, v in hub['log_scalars'].items())
        out['message_hub'] = hub
    schedulers = out.get('param_schedulers')

    def clean(state):
        return {k: v for k, v in state.items() if not callable(v) or isinstance(v, torch.Tensor)
                } if isinstance(state, dict) else state

    if isinstance(schedulers, dict):
        out['param_schedulers'] = {n: [clean(s) for s in group] for n, group in schedulers.items()}
    elif isinstance(schedulers, list):
        out['param_schedulers'] = [clean(s) for s in schedulers]
    return out


def restore_mmengine_state(obj: Any) -> Any:
    """Real ``HistoryBuffer`` objects in the message hub; legacy markers dropped."""
    if not isinstance(obj, dict):
        return obj
    hub = obj.get('message_hub')
    if isinstance(hub, dict) and isinstance(hub.get('log_scalars'), dict):
        scalars = hub['log_scalars']
        for key in list(scalars):
            scalars[key] = _plain_to_buffer(scalars[key])
    for state in _scheduler_states(obj):
        for key in [k for k, v in state.items() if isinstance(v, Dropped)]:
            del state[key]
    return obj
