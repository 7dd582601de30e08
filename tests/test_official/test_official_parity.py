"""The authors' checkpoints: conversion, refusal of bad files, and stage-by-stage parity.

The parity reference (tgrip/official/data/, see its README) holds what the authors' own
model computed from rule-defined weights (tgrip.official.parity: every tensor a function
of its key and shape; nothing is stored) at 4096 probe positions of every stage's output.
"""
import functools
import os
import os.path as osp
import re
import subprocess
import sys

import pytest
import torch

from tgrip.official import (PROBE_FIXTURES, OfficialCheckpointError, build_model_from_config,
                            check_against_model, convert_official_checkpoint,
                            convert_official_state_dict, fixture_inputs, load_probe_fixture,
                            probe_errors, rule_images, rule_state_dict, run_probes)

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
CFG = {('b16', 'long'): 'configs/official/tgrip_official_clipb16_long.py',
       ('b16', 'short'): 'configs/official/tgrip_official_clipb16_short.py',
       ('l14', 'long'): 'configs/official/tgrip_official_clipl14_long.py'}
CONVERTER = osp.join(REPO, 'tools', 'model_converters', 'tgrip_official_to_mmengine.py')


@pytest.fixture(autouse=True)
def _in_repo(monkeypatch):
    monkeypatch.chdir(REPO)  # the default configs are repository paths


@pytest.fixture(scope='module')
def rule_state():
    return rule_state_dict()


def _save_lightning(path, state):
    # as their files: a state_dict under net. plus hyper-parameter objects beside it
    torch.save(dict(state_dict=state, epoch=3, global_step=10,
                    hyper_parameters=dict(optimizer=functools.partial(torch.optim.AdamW,
                                                                      lr=3e-4))), path)


def test_every_key_placed_or_dropped_with_reason(rule_state):
    converted, report = convert_official_state_dict(rule_state)
    assert report['unplaced'] == []
    reasons = [why for _, why in report['dropped']]
    assert sum('stride-32' in r for r in reasons) == 162
    assert sum('layers 1-5' in r for r in reasons) == 5 * 28
    assert sum('shortcut' in r for r in reasons) == 12
    # to_kv is split into to_k / to_v: one more tensor per transformer layer (2 blocks x 3)
    assert len(converted) == len(rule_state) - len(reasons) + 6
    model = build_model_from_config(CFG[('b16', 'long')], 512)
    assert check_against_model(converted, model) == []


def test_converter_round_trip_and_report(tmp_path, rule_state):
    src, dst = str(tmp_path / 'rule.ckpt'), str(tmp_path / 'out' / 'rule.pth')
    _save_lightning(src, rule_state)
    res = subprocess.run([sys.executable, CONVERTER, src, dst], capture_output=True, text=True,
                         cwd=REPO)
    assert res.returncode == 0, res.stderr
    assert 'dropped  162' in res.stdout and 'functools.partial' in res.stdout
    ckpt = torch.load(dst, map_location='cpu', weights_only=True)
    state = ckpt['state_dict']
    # bit-identical values under the new names
    net = {k[len('net.'):]: v for k, v in rule_state.items()}
    assert torch.equal(state['bev_encoder.bev_queries'], net['query_gen.query'].reshape(-1, 128))
    assert torch.equal(state['bev_encoder.layers.0.cross_attn.deformable_attention.value_proj.'
                             'weight'],
                       net['view_transform.ca_layers.5.deformable_attention.value_proj.weight'])
    kv = net['temporal.blocks.1.space_transformer.layers.0.0.fn.to_kv.weight']
    assert torch.equal(torch.cat([state['temporal.blocks.1.spatial.to_k.weight'],
                                  state['temporal.blocks.1.spatial.to_v.weight']]), kv)
    assert torch.equal(state['head.task_heads.segmentation.pyramid.decoder.0.0.main.0.weight'],
                       net['heads.map_out.binimg.0.BEV_decoder.conv.0.upconv_1_1.layers.0.weight'])
    model = build_model_from_config(CFG[('b16', 'long')], 512)
    missing, unexpected = model.load_state_dict(state, strict=False)
    assert unexpected == [] and all(k.startswith('loss_weighting.') for k in missing)
    assert osp.isfile(dst + '.convert.json')


def test_768d_head_converts_into_the_clipl14_config(tmp_path):
    src, dst = str(tmp_path / 'l14.ckpt'), str(tmp_path / 'l14.pth')
    _save_lightning(src, rule_state_dict(salt=5, semantic_dim=768))
    report = convert_official_checkpoint(src, dst)  # config chosen by the head width
    assert report['config'] == CFG[('l14', 'long')] and report['semantic_dim'] == 768
    state = torch.load(dst, map_location='cpu', weights_only=True)['state_dict']
    assert state['semantic_head.out_layer.weight'].shape == (768, 1024, 1, 1)
    # and a 768-d file does not fit a 512-d config: refused, nothing written
    with pytest.raises(OfficialCheckpointError, match='shape mismatch semantic_head.out_layer'):
        convert_official_checkpoint(src, str(tmp_path / 'x.pth'), CFG[('b16', 'long')])
    assert not osp.exists(tmp_path / 'x.pth')


def test_fine_tune_target_keeps_same_meaning_tensors(tmp_path, rule_state):
    src, dst = str(tmp_path / 'rule.ckpt'), str(tmp_path / 'default.pth')
    _save_lightning(src, rule_state_dict(semantic_dim=768))
    report = convert_official_checkpoint(src, dst, 'configs/tgrip_clipl14_long.py',
                                         target='default')
    state = torch.load(dst, map_location='cpu', weights_only=True)
    fresh = set(state['meta']['fresh_keys'])
    # new in the fixed architecture: temporal self-attention, encoder layers 2-6, the
    # factorised positional embedding
    assert 'bev_encoder.layers.0.self_attn.attn.sampling_offsets.weight' in fresh
    assert 'bev_encoder.layers.5.ffn.0.weight' in fresh and 'bev_encoder.row_embed' in fresh
    kept = state['state_dict']
    assert 'bev_encoder.layers.0.cross_attn.output_proj.weight' in kept
    assert 'temporal.unpatch.weight' in kept and 'semantic_head.out_layer.weight' in kept
    assert not any(k.startswith(('bev_neck.', 'head.task_heads.offsets.')) for k in kept)
    dropped = dict(report['dropped'])
    assert 'self-attention' in dropped['bev_encoder.layers.0.self_attn.mlp_out.weight']
    model = build_model_from_config('configs/tgrip_clipl14_long.py', 768)
    missing, unexpected = model.load_state_dict(kept, strict=False)
    assert unexpected == [] and set(missing) == fresh


def test_bad_files_are_refused_and_nothing_written(tmp_path, rule_state):
    good = str(tmp_path / 'good.ckpt')
    _save_lightning(good, rule_state)
    truncated = str(tmp_path / 'truncated.ckpt')
    with open(good, 'rb') as f, open(truncated, 'wb') as g:
        g.write(f.read()[:1 << 20])
    wrong = str(tmp_path / 'wrong.ckpt')
    torch.save(dict(state_dict={'net.conv1.weight': torch.zeros(64, 3, 7, 7),
                                'net.fc.weight': torch.zeros(10, 512)}), wrong)
    marker = tmp_path / 'pwned'

    class Evil:
        def __reduce__(self):
            return (os.system, (f'touch {marker}', ))

    evil = str(tmp_path / 'evil.ckpt')
    torch.save(dict(state_dict={'net.query_gen.query': torch.zeros(1)}, callbacks=Evil()), evil)
    for path, message in ((truncated, 'not a readable PyTorch checkpoint'),
                          (wrong, 'no TGRIP network'),
                          (evil, 'refused to load.*system'),
                          (str(tmp_path / 'absent.ckpt'), 'no such file')):
        dst = tmp_path / (osp.basename(path) + '.pth')
        res = subprocess.run([sys.executable, CONVERTER, path, str(dst)], capture_output=True,
                             text=True, cwd=REPO)
        assert res.returncode == 1
        assert re.search(message, res.stderr), res.stderr
        assert not dst.exists() and not list(tmp_path.glob('*.tmp*'))
    assert not marker.exists()


def test_stage_parity_with_the_authors_forward_long_and_short():
    """Every probed stage within 1e-4 of the std of the authors' tensor, both ranges.

    The backbone and neck do not depend on the grid (the fixture's values are identical for
    both ranges), so the short range reuses them; the semantic head (the costliest stage, grid
    independent too) is checked on the long range only here; tools/model_converters/
    check_official_parity.py checks every tensor of both.
    """
    torch.manual_seed(0)
    state, _ = convert_official_state_dict(rule_state_dict())
    cache = {}
    for rng, with_semantic in (('long', True), ('short', False)):
        fixture = load_probe_fixture(PROBE_FIXTURES[rng])
        model = build_model_from_config(CFG[('b16', rng)], 512 if with_semantic else None)
        model.load_state_dict({k: v for k, v in state.items()
                               if with_semantic or not k.startswith('semantic_head.')},
                              strict=False)
        model.eval()
        images = rule_images(3, 6, *fixture['meta']['img'])
        errors = probe_errors(run_probes(model, fixture_inputs(fixture, images), cache),
                              fixture)
        if not with_semantic:
            errors = {k: v for k, v in errors.items() if 'semantic' not in k}
        assert len(errors) >= 14
        bad = {k: v for k, v in errors.items() if v is None or v > 1e-4}
        assert not bad, f'{rng}: {bad}'
        del model
