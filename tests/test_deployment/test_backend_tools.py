"""``--backend`` of tools/test.py and tools/stream.py: the exported graph gives the torch
backend's IoU / VPQ on the demo data, and a scene streams through the two streaming graphs."""
import json
import os.path as osp

import pytest

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

pytest.importorskip('onnx', reason='the deploy extra (pip install -e .[deploy]) is not '
                    'installed')
pytest.importorskip('onnxruntime', reason='the deploy extra is not installed')
pytest.importorskip('openvino', reason='the deploy extra is not installed')

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def test_test_tool_backend_gives_the_torch_metrics(tmp_path, demo_export):
    """tools/test.py on the demo data: the exported graph of the checkpoint (--graph-dir: the
    fixture's export of these weights) gives the torch backend's IoU / VPQ."""
    tool = load_tool('test')
    metrics = {}
    for backend in ('torch', 'onnxruntime'):
        extra = [] if backend == 'torch' else ['--graph-dir', demo_export['dirs']['full']]
        metrics[backend] = tool.main([DEMO_CFG, demo_export['ckpt'], '--work-dir',
                                      str(tmp_path / backend), '--backend', backend, *extra,
                                      '--cfg-options', *demo_export['options']])
    ref, got = metrics['torch'], metrics['onnxruntime']
    assert ref['bev/num_windows'] == got['bev/num_windows'] > 0
    for key in ('bev/iou', 'bev/vpq'):
        assert abs(ref[key] - got[key]) <= 1e-6, (key, ref[key], got[key])
    assert ref['bev/iou'] > 0  # the comparison is not between empty maps


def test_stream_tool_on_the_streaming_graphs(tmp_path, demo_dataroot, demo_export):
    import mmengine
    scene = mmengine.load(osp.join(demo_dataroot, 'tgrip_infos_val.pkl'))['data_list'][0][
        'scene_name']
    out = tmp_path / 'stream'
    summary = load_tool('stream').main([
        DEMO_CFG, demo_export['ckpt'], '--scene', scene, '--out-dir', str(out),
        '--max-frames', '4', '--no-gif', '--backend', 'openvino', '--graph-dir',
        demo_export['dirs']['streaming'], '--cfg-options', *demo_export['options']])
    assert summary['backend'] == 'openvino'
    records = json.loads((out / 'latency.json').read_text())['records']
    assert len(records) == 4 and all(r['timings_ms']['image_features'] > 0 for r in records)
    assert len(list(out.glob('*.png'))) == 4


def test_benchmark_backend_rows_each_in_its_own_process():
    from tgrip.benchmarking import bench_backends, format_table
    rows = bench_backends(DEMO_CFG, ('torch', 'onnxruntime'), warmup=0, repeats=1,
                          modes=('network', ))
    assert [(r['backend'], r['mode']) for r in rows] == [('torch', 'network'),
                                                         ('onnxruntime', 'network')]
    for r in rows:
        assert 'error' not in r, r
        assert r['warmup'] == 0 and len(r['times_s']) == 1 and r['peak_rss_mib'] > 100
    assert rows[1]['ratio'] > 0
    assert 'onnxruntime: network (full window)' in format_table(rows)


def test_benchmark_streaming_row_runs_the_streaming_predictor(demo_dataroot):
    from tgrip.benchmarking import bench_backends
    rows = bench_backends(DEMO_CFG, ('torch', ), warmup=0, repeats=2, modes=('streaming', ),
                          cfg_options={'test_dataloader.dataset.data_root':
                                       demo_dataroot + '/'})
    assert 'error' not in rows[0], rows[0]
    assert rows[0]['inputs'].startswith('StreamingPredictor on') and len(rows[0]['times_s']) == 2
