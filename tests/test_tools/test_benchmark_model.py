"""tools/benchmark.py --model / --metric: rows, table and JSON (tiny config, one timed pass)."""
import json
import os.path as osp

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

DEMO_TGRIP = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')


def test_model_and_metric_sections(tmp_path, capsys):
    tool = load_tool('benchmark')
    out = tmp_path / 'bench.json'
    # a root without infos: synthetic inputs of the config's image size
    rows = tool.main(['--model', DEMO_TGRIP, '--metric', DEMO_TGRIP, '--repeats', '1',
                      '--warmup', '0', '--windows', '2', '--threads', '1', '--json', str(out),
                      '--cfg-options', f'test_dataloader.dataset.data_root={tmp_path}/'])
    params = [r for r in rows if r['section'] == 'model' and r['mode'] == 'params'][0]
    assert params['total'] == sum(params['per_module'].values())
    assert params['semantic_head'] > 0 and params['inference'] < params['total']
    timed = [r for r in rows if r['section'] == 'model' and r['mode'] != 'params']
    assert {r['mode'] for r in timed} == {'network', 'streaming', '+semantic', 'predict'}
    stream = [r for r in timed if r['mode'] == 'streaming'][0]
    assert stream['ratio_to_network'] > 0 and len(stream['times_ms']) == 1
    assert all(r['latency_ms'] > 0 and r['inputs'] == 'synthetic' for r in timed)
    assert timed[0]['img_shape'] == (1, 3, 6, 3, 112, 200)
    metric = [r for r in rows if r['section'] == 'metric'][0]
    from tgrip.geometry.bev_grid import bev_grid_size
    from tgrip.utils import load_config
    grid = tuple(bev_grid_size(dict(load_config(DEMO_TGRIP).model.bev_grid)))
    assert metric['grid'] == grid and metric['postprocess_ms_per_window'] > 0
    table = capsys.readouterr().out
    assert '| model |' in table and '| metric |' in table and 'ms/window' in table
    assert 'streaming (per frame, window full)' in table and 'x network' in table
    saved = json.loads(out.read_text())
    assert saved['machine']['torch_threads'] == 1 and len(saved['rows']) == len(rows)


def test_winograd_rows_time_a_converted_copy_and_report_its_error(tmp_path, capsys):
    tool = load_tool('benchmark')
    rows = tool.main(['--model', DEMO_TGRIP, '--modes', 'network', 'streaming', '--winograd',
                      '--repeats', '1', '--warmup', '0', '--threads', '1', '--cfg-options',
                      f'test_dataloader.dataset.data_root={tmp_path}/'])
    timed = [(r['variant'], r['mode']) for r in rows if r['mode'] in ('network', 'streaming')]
    assert timed == [('eager', 'network'), ('eager', 'streaming'), ('winograd', 'network'),
                     ('winograd', 'streaming')]
    fast = [r for r in rows if r.get('variant') == 'winograd' and r['mode'] == 'network'][0]
    errors = fast['max_diff_over_std']
    assert set(errors) >= {'segmentation', 'flow', 'centerness'}
    # a different kernel (not 0) within float error (the demo net's neck and heads convert)
    assert all(0 < e < 1e-4 for e in errors.values()), errors
    assert 'winograd' in capsys.readouterr().out


def test_train_step_rows_with_and_without_checkpointing(tmp_path):
    from tgrip.utils.benchmarking import bench_train_step, format_table
    rows = bench_train_step(DEMO_TGRIP, {'test_dataloader.dataset.data_root': f'{tmp_path}/'},
                            'cpu')
    assert [r['with_cp'] for r in rows] == [False, True]
    assert all(r['latency_ms'] > 0 and r['img_hw'] == (112, 200) for r in rows)
    assert 'with_cp=True' in format_table(rows)


def test_gather_backward_rows_interleave_the_backwards(tmp_path, monkeypatch):
    """--gather-backward: the three variants timed in alternation, each a model built with its
    gather_backward; they really run their own backward: ours sorted / chunked, the baseline
    F.embedding_bag's (calls counted, not timed)."""
    import tgrip.models.layers.ms_deform_attn_gather as gather
    import tgrip.models.layers.weighted_row_sum as wrs
    from tgrip.utils.benchmarking import bench_gather_backward, format_table
    asked, ran = [], []
    row_sum, backward = gather.weighted_row_sum, wrs.WeightedRowSum.backward
    monkeypatch.setattr(gather, 'weighted_row_sum', lambda *args: asked.append(args[3]) or
                        row_sum(*args))
    monkeypatch.setattr(wrs.WeightedRowSum, 'backward', staticmethod(
        lambda ctx, grad: ran.append(ctx.backward_mode) or backward(ctx, grad)))
    rows = bench_gather_backward(DEMO_TGRIP, repeats=1, device='cpu', cfg_options={
        'test_dataloader.dataset.data_root': f'{tmp_path}/'})
    assert [r['gather'] for r in rows] == [
        'row-sum backward (default)', 'embedding_bag backward',
        'row-sum backward, chunked index_add_ (other devices)']
    # every variant's gathers asked for its backward, once per gather of each of 2 rounds;
    # ours ran for 'auto' and 'chunked' only (the builtin one is F.embedding_bag's)
    per_mode = {mode: asked.count(mode) for mode in ('auto', 'builtin', 'chunked')}
    assert set(asked) == set(per_mode) and len(set(per_mode.values())) == 1
    assert sorted(set(ran)) == ['auto', 'chunked']
    assert ran.count('auto') == ran.count('chunked') == per_mode['auto']
    assert rows[1]['ratio'] == 1.0 and all(len(r['rounds_ms']) == 1 for r in rows)
    assert 'embedding_bag backward' in format_table(rows)


def test_contention_rows_measure_each_setting_in_its_own_process():
    """One round, one step: the measured process runs with the setting's environment (1 thread
    here, idle and beside the spinning process) and the row reports both times."""
    import pytest

    from tgrip.utils.benchmarking import bench_contention, format_table
    config = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
    (row, ) = bench_contention(config, steps=1, warmup=0, rounds=1,
                               settings=['1-thread'])
    assert row['threads_idle'] == row['threads_busy'] == 1
    assert row['idle_s'] > 0 and row['busy_s'] > 0
    assert row['busy_over_idle'] == pytest.approx(row['busy_s'] / row['idle_s'])
    assert '| contention | tgrip_tiny_train.py |' in format_table([row])
    assert row['setting'].startswith('1 thread') and row['malloc_tuned'] is False
    with pytest.raises(ValueError, match='unknown thread settings'):
        bench_contention(config, settings=['8 threads'])


def test_grid_sample_attention_rows_time_a_rebuilt_copy_and_report_its_error(tmp_path):
    """--grid-sample-attention: a copy built with impl='grid_sample' (the exported graphs'
    form, same weights) is timed beside the eager gather, with its output error."""
    rows = load_tool('benchmark').main([
        '--model', DEMO_TGRIP, '--modes', 'network', '--grid-sample-attention', '--repeats', '1',
        '--warmup', '0', '--threads', '1', '--cfg-options',
        f'test_dataloader.dataset.data_root={tmp_path}/'])
    timed = [r['variant'] for r in rows if r['mode'] == 'network']
    assert timed == ['eager', 'grid_sample attention']
    errors = [r for r in rows if r.get('variant') == 'grid_sample attention'][0][
        'max_diff_over_std']
    assert set(errors) >= {'segmentation', 'flow', 'centerness'}
    assert all(0 < e < 1e-4 for e in errors.values()), errors  # another kernel, float rounding
