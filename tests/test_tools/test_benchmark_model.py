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
