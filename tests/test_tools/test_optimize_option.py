"""--optimize of tools/test.py and tools/stream.py: the names are checked by the parser, the
option is refused beside a runtime backend, and the tools run the optimised loaded model."""
import json
import os.path as osp

import pytest
import torch

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

TINY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
LOADERS = ('train_dataloader', 'val_dataloader', 'test_dataloader')
ALL = dict(fold_bn=True, winograd=True, fast_gelu=True)


@pytest.mark.parametrize('tool', ['test', 'stream'])
def test_the_parsers_read_and_check_the_names(tool):
    parse = load_tool(tool).parse_args
    head = [TINY, 'x.pth'] + (['--scene', 's'] if tool == 'stream' else [])
    assert parse(head).optimize is None
    assert parse(head + ['--optimize', 'all']).optimize == ALL
    assert parse(head + ['--optimize', 'fold_bn,fast_gelu']).optimize == dict(
        fold_bn=True, winograd=False, fast_gelu=True)
    with pytest.raises(SystemExit):
        parse(head + ['--optimize', 'fold-bn'])
    with pytest.raises(SystemExit):
        parse(head + ['--optimize', 'all', '--backend', 'onnxruntime'])


def _spy(monkeypatch, module):
    """Record the models that ``module.optimize_for_inference`` rewrites."""
    seen = []
    original = module.optimize_for_inference

    def spy(model, **kwargs):
        seen.append((original(model, **kwargs), kwargs))
        return seen[-1][0]
    monkeypatch.setattr(module, 'optimize_for_inference', spy)
    return seen


def test_the_test_tool_evaluates_the_optimised_checkpoint(tmp_path, demo_dataroot,
                                                          monkeypatch):
    import tgrip.apis
    from mmengine.registry import init_default_scope

    from tgrip.registry import MODELS
    from tgrip.utils import load_config, register_all_modules
    options = [f'{loader}.dataset.data_root={demo_dataroot}' for loader in LOADERS]
    register_all_modules(init_default_scope=False)
    init_default_scope('tgrip')
    plain = MODELS.build(load_config(TINY).model)
    with torch.no_grad():
        for p in plain.parameters():
            p.add_(0.01)  # weights the tool's own initialisation does not give
        for m in plain.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_var.fill_(2.0)
    ckpt = tmp_path / 'plain.pth'
    torch.save(dict(state_dict=plain.state_dict()), str(ckpt))
    seen = _spy(monkeypatch, tgrip.apis)
    metrics = load_tool('test').main([TINY, str(ckpt), '--work-dir', str(tmp_path / 'w'),
                                      '--optimize', 'all', '--cfg-options', *options])
    assert 'bev/vpq' in metrics
    ((model, kwargs), ) = seen
    assert kwargs == ALL
    report = model.inference_optimizations
    assert report['fold_bn'] and report['winograd']
    # the checkpoint was loaded, then folded: a ConvModule's convolution holds the fold of
    # the checkpoint's convolution and batch norm
    from tgrip.models.layers import folded_conv_parameters
    bn = next(n for n in report['fold_bn'] if n.startswith('head') and n.endswith('.bn'))
    conv = bn[:-len('bn')] + 'conv'
    weight, bias = folded_conv_parameters(plain.get_submodule(conv), plain.get_submodule(bn))
    assert torch.equal(model.get_submodule(conv).weight, weight)
    assert torch.equal(model.get_submodule(conv).bias, bias)


def test_the_stream_tool_streams_the_optimised_model(tmp_path, demo_dataroot, monkeypatch):
    import mmengine

    import tgrip.apis.inference
    scene = mmengine.load(osp.join(demo_dataroot, 'tgrip_infos_val.pkl'))['data_list'][0][
        'scene_name']
    seen = _spy(monkeypatch, tgrip.apis.inference)
    out = tmp_path / 'stream'
    summary = load_tool('stream').main([
        DEMO_CFG, 'none', '--scene', scene, '--out-dir', str(out), '--max-frames', '3',
        '--no-gif', '--optimize', 'all',
        '--cfg-options', f'test_dataloader.dataset.data_root={demo_dataroot}/'])
    assert summary['optimize'] == ALL
    assert json.loads((out / 'latency.json').read_text())['optimize'] == ALL
    assert len(summary['records']) == 3
    assert all(r['timings_ms']['total'] > 0 for r in summary['records'])
    ((model, kwargs), ) = seen
    assert kwargs == ALL and model.inference_optimizations['winograd']
