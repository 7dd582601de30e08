"""FrozenAwareOptimWrapperConstructor builds what mmengine's default constructor builds, with
one log line for the frozen parameters instead of a warning per tensor."""
import logging

import torch.nn as nn
from mmengine.logging import MMLogger
from mmengine.optim import DefaultOptimWrapperConstructor

from tgrip.registry import OPTIM_WRAPPER_CONSTRUCTORS


def model_with_frozen_part():
    model = nn.Module()
    model.backbone = nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4), nn.Conv2d(4, 4, 1))
    model.semantic_head = nn.Linear(4, 2)
    for p in model.backbone.parameters():
        p.requires_grad_(False)
    return model


class Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())

    @property
    def text(self):
        return '\n'.join(self.lines)

    def clear(self):
        self.lines = []


def test_same_groups_one_line():
    logger = MMLogger.get_instance('test_frozen_aware_constructor', log_level='INFO')
    assert MMLogger.get_current_instance() is logger  # where print_log(logger='current') goes
    caplog = Records()
    logger.addHandler(caplog)
    cfg = dict(type='OptimWrapper', optimizer=dict(type='AdamW', lr=1e-3))
    paramwise = dict(custom_keys={'semantic_head': dict(lr_mult=10.0)})
    model = model_with_frozen_part()
    ours = OPTIM_WRAPPER_CONSTRUCTORS.build(dict(
        type='FrozenAwareOptimWrapperConstructor', optim_wrapper_cfg=cfg,
        paramwise_cfg=paramwise))(model)
    text = caplog.text
    assert 'is skipped since its requires_grad=False' not in text
    assert 'optimizer: 6 parameter tensors (' in text and 'not trained' in text
    assert not logger.filters  # the filter is gone after the build
    # mmengine's own constructor: the same groups and learning rates, and its warnings
    caplog.clear()
    theirs = DefaultOptimWrapperConstructor(cfg, paramwise)(model)
    assert caplog.text.count('is skipped since its requires_grad=False') == 6

    def groups(w):
        return [(tuple(id(p) for p in g['params']), g['lr']) for g in w.optimizer.param_groups]
    assert groups(ours) == groups(theirs)
    # with a paramwise_cfg mmengine leaves the frozen tensors out: only the head's two remain
    assert [g['lr'] for g in ours.optimizer.param_groups] == [1e-2, 1e-2]
    logger.removeHandler(caplog)
