"""tgrip.apis.optimize_for_inference: how the step is asked for (API, config dict, CLI names),
what it refuses, and that an export never takes a folded model."""
import copy

import pytest
import torch
from mmengine.config import Config
from torch import nn

from tests.fixtures.bev_batch import tiny_model_cfg
from tgrip.apis import (ExportError, build_export_model, optimize_for_inference,
                        optimize_options)
from tgrip.apis.optimize import OPTIMIZE_DEFAULTS, tool_optimize_options
from tgrip.registry import MODELS

ALL = dict(fold_bn=True, winograd=True, fast_gelu=True)


def test_names_lists_and_dicts_read_as_keyword_arguments():
    for off in (None, False, '', 'none', ' None '):
        assert optimize_options(off) is None
    assert optimize_options(True) == OPTIMIZE_DEFAULTS == dict(fold_bn=True, winograd=False,
                                                              fast_gelu=False)
    assert optimize_options('all') == optimize_options(['all']) == ALL
    # names: exactly those
    assert optimize_options('winograd, fast_gelu') == dict(fold_bn=False, winograd=True,
                                                           fast_gelu=True)
    assert optimize_options(('fold_bn', )) == OPTIMIZE_DEFAULTS
    # a dict: keyword arguments over the defaults
    assert optimize_options(dict(winograd=True)) == dict(fold_bn=True, winograd=True,
                                                         fast_gelu=False)
    with pytest.raises(ValueError, match="unknown inference optimisation 'fold-bn'; did you "
                       "mean 'fold_bn'"):
        optimize_options('fold-bn,winograd')
    with pytest.raises(ValueError, match='winograd must be True or False'):
        optimize_options(dict(winograd=1))
    with pytest.raises(ValueError, match='fast_gelu must be True or False'):
        optimize_for_inference(nn.Sequential(), fast_gelu='yes')


def test_the_tool_option_is_refused_beside_a_runtime_backend():
    assert tool_optimize_options(None, 'onnxruntime') is None
    assert tool_optimize_options('all', 'torch') == ALL
    with pytest.raises(ValueError, match='--optimize: unknown'):
        tool_optimize_options('gelu')
    with pytest.raises(ValueError, match='with --backend openvino the network is the '
                       'exported graph'):
        tool_optimize_options('fold_bn', 'openvino')


def test_a_wrapped_model_is_optimised_inside_its_wrapper():
    from mmengine.model import is_model_wrapper
    from mmengine.registry import MODEL_WRAPPERS

    class Wrapper(nn.Module):  # what the Runner holds under a launcher: the model as .module
        def __init__(self, module):
            super().__init__()
            self.module = module

    MODEL_WRAPPERS.register_module(name='OptimizeTestWrapper', module=Wrapper, force=True)
    net = nn.Sequential(nn.Conv2d(2, 2, 1), nn.BatchNorm2d(2))
    wrapped = Wrapper(net)
    assert is_model_wrapper(wrapped)
    assert optimize_for_inference(wrapped) is wrapped
    assert net.inference_optimizations == dict(fold_bn=['1'])
    assert not hasattr(wrapped, 'inference_optimizations')


def test_an_export_takes_the_plain_model_not_a_folded_one():
    cfg = Config(dict(model=tiny_model_cfg().model))
    torch.manual_seed(0)
    plain = MODELS.build(cfg.model).eval()
    exported = build_export_model(cfg, plain)  # the plain weights load into the export form
    name = 'neck.' + next(n for n, m in plain.neck.named_modules() if isinstance(m, nn.Conv2d))
    assert torch.equal(exported.get_submodule(name).weight, plain.get_submodule(name).weight)
    # winograd alone keeps the state dict: still exportable, as the plain weights
    assert build_export_model(cfg, optimize_for_inference(
        copy.deepcopy(plain), fold_bn=False, winograd=True)) is not None
    with pytest.raises(ExportError, match='batch norms were folded'):
        build_export_model(cfg, optimize_for_inference(copy.deepcopy(plain)))
