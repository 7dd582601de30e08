"""ONNX export of the demo model: the exportable forms equal the default model, the graphs hold
only default-domain ops, ONNX Runtime and OpenVINO equal PyTorch eager (full and streaming
splits), the streaming graphs equal the full graph, and failures leave no graph behind."""
import json
import os
import os.path as osp
import shutil

import pytest
import torch

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

onnx = pytest.importorskip('onnx', reason='the deploy extra (pip install -e .[deploy]) is not '
                           'installed')
pytest.importorskip('onnxruntime', reason='the deploy extra is not installed')
pytest.importorskip('openvino', reason='the deploy extra is not installed')

from tgrip.apis import (BackendError, ExportError, StreamingPredictor,  # noqa: E402
                        attach_runtime_backend, build_backend, build_export_model,
                        export_from_config, export_model_cfg, graph_domains,
                        scene_frame_infos)
from tgrip.apis.onnx_export import example_inputs  # noqa: E402

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
BACKENDS = ('onnxruntime', 'openvino')
# max |runtime - eager| / std(eager) per output (docs/deployment.md)
TOL = 1e-4


def rel_err(ours, ref):
    return {k: float((ours[k] - ref[k]).abs().max() / ref[k].std()) for k in ref}


@pytest.fixture
def demo(demo_export):
    return demo_export


def test_export_forms_equal_the_default_model(demo):
    """Packed camera plan, rigid inverses and grid_sample sampling: the same network."""
    model = build_export_model(demo['cfg'], demo['model'])
    enc = model.bev_encoder
    assert enc.pose_inverse == 'rigid' and model.semantic_head is None
    assert all(layer.cross_attn.plan_mode == 'packed' and layer.ffn_chunk is None
               and layer.cross_attn.deformable_attention.impl == 'grid_sample'
               and layer.self_attn.attn.impl == 'grid_sample' for layer in enc.layers)
    assert demo['model'].bev_encoder.layers[0].cross_attn.plan_mode == 'sparse'
    with torch.no_grad():
        out = model._forward(demo['inputs'])
    errors = rel_err(out, demo['ref'])
    assert max(errors.values()) <= TOL, errors
    # the queries a camera does not see really are a part of the window (the mask matters)
    _, mask = enc.project_pillars(demo['inputs']['cam2img'], demo['inputs']['cam2ego'],
                                  demo['inputs']['ego2present'], None, (112, 200))
    visible = mask.any(-1).float().mean().item()
    assert 0.05 < visible < 0.95


def test_graphs_hold_only_default_domain_ops(demo):
    for split, files in (('full', ['full.onnx']), ('streaming', ['image_encoder.onnx',
                                                                 'bev.onnx'])):
        assert sorted(f for f in os.listdir(demo['dirs'][split]) if f.endswith('.onnx')) \
            == sorted(files)
        for name in files:
            path = osp.join(demo['dirs'][split], name)
            assert set(graph_domains(path)) <= {'', 'ai.onnx'}, (name, graph_domains(path))
            proto = onnx.load(path)
            assert not proto.functions
            assert all(o.version >= 17 for o in proto.opset_import if o.domain in ('', 'ai.onnx'))
            ops = {n.op_type for n in proto.graph.node}
            assert not ops & {'Inverse', 'NonZero', 'Loop', 'If'}, ops
            if name != 'image_encoder.onnx':
                # the deformable attention and the packed camera plan are in the graph
                assert {'GridSample', 'TopK', 'ScatterElements'} <= ops, ops
    for name in os.listdir(demo['dirs']['full']):  # no temporary file left
        assert not name.endswith('.tmp'), name


@pytest.mark.parametrize('split', ['full', 'streaming'])
@pytest.mark.parametrize('backend', BACKENDS)
def test_runtime_equals_eager(demo, backend, split):
    runtime = build_backend(backend, demo['dirs'][split], num_threads=1)
    out = runtime(demo['inputs'])
    assert sorted(out) == sorted(demo['ref'])
    for k, v in out.items():
        assert v.shape == demo['ref'][k].shape and v.dtype == torch.float32
    errors = rel_err(out, demo['ref'])
    assert max(errors.values()) <= TOL, errors


@pytest.mark.parametrize('backend', BACKENDS)
def test_streaming_graphs_equal_the_full_graph(demo, backend):
    full = build_backend(backend, demo['dirs']['full'], 1)(demo['inputs'])
    stream = build_backend(backend, demo['dirs']['streaming'], 1)(demo['inputs'])
    errors = rel_err(stream, full)
    assert max(errors.values()) <= TOL, errors


def test_packed_plan_pair_count_is_checked_by_the_backends(demo, tmp_path):
    """The BEV graphs output each frame's visible (camera, query) pairs (the eager count); a
    backend refuses a window with more pairs than the manifest's slots."""
    manifest = json.load(open(osp.join(demo['dirs']['full'], 'graphs.json')))
    enc = demo['model'].bev_encoder
    inputs = demo['inputs']
    pairs = enc.camera_pairs(inputs['cam2img'], inputs['cam2ego'], inputs['ego2present'], None,
                             (112, 200))
    num_query = enc.bev_h * enc.bev_w
    assert manifest['camera_pairs'] == dict(output='camera_pairs', slots=2 * num_query)
    assert manifest['graphs']['full']['outputs'][-1] == 'camera_pairs'
    assert num_query <= int(pairs.min()) and int(pairs.max()) < manifest['camera_pairs']['slots']
    runtime = build_backend('onnxruntime', demo['dirs']['full'], 1)
    feeds = {k: inputs[k] for k in ('imgs', 'cam2img', 'cam2ego', 'ego2present', 'ego_prev2cur',
                                    'bev_aug')}
    assert torch.equal(runtime.run_graph('full', feeds)[-1], pairs)
    tight = tmp_path / 'tight'
    shutil.copytree(demo['dirs']['full'], tight)
    manifest['camera_pairs']['slots'] = int(pairs.max()) - 1
    json.dump(manifest, open(tight / 'graphs.json', 'w'))
    with pytest.raises(BackendError, match='export again with a larger'):
        build_backend('openvino', str(tight), 1)(inputs)


def test_batch_of_two_runs_window_by_window(demo):
    runtime = build_backend('onnxruntime', demo['dirs']['full'], 1)
    other = example_inputs(None, (112, 200), seed=1)
    batch = {k: torch.cat([demo['inputs'][k], other[k]]) for k in demo['inputs']}
    out = runtime(batch)
    single = runtime(other)
    for k in out:
        assert out[k].shape[0] == 2
        torch.testing.assert_close(out[k][1:], single[k])


@pytest.mark.parametrize('backend', BACKENDS)
def test_streaming_predictor_on_a_backend_over_a_scene(demo, backend):
    model, cfg = demo['model'], demo['cfg']
    frames = scene_frame_infos(cfg, None, split='val')
    frames = [f for f in frames if f['scene_name'] == frames[0]['scene_name']]
    eager = StreamingPredictor(model)
    runtime = StreamingPredictor(model, backend=build_backend(backend, demo['dirs']['streaming'],
                                                              1))
    same_instances = 0
    for info in frames:
        a, b = eager(info), runtime(info)
        assert a.window_tokens == b.window_tokens
        errors = rel_err(b.outputs, a.outputs)
        assert max(errors.values()) <= TOL, errors
        seg_a, seg_b = a.data_sample.pred_segmentation, b.data_sample.pred_segmentation
        assert (seg_a == seg_b).float().mean() >= 0.999
        same_instances += int(torch.equal(a.data_sample.pred_instance,
                                          b.data_sample.pred_instance))
    assert same_instances >= len(frames) - 1, (same_instances, len(frames))
    with pytest.raises(ValueError, match='streaming split'):
        StreamingPredictor(model, backend=build_backend(backend, demo['dirs']['full'], 1))


def test_predict_through_an_attached_backend(demo):
    model = demo['model']
    with torch.no_grad():
        ref = model.predict(demo['inputs'])[0]
    try:
        runtime = attach_runtime_backend(model, 'openvino', demo['dirs']['full'])
        assert model.runtime_backend is runtime
        with torch.no_grad():
            got = model.predict(demo['inputs'])[0]
    finally:
        attach_runtime_backend(model, 'torch')
    assert model.runtime_backend is None
    assert (got.pred_segmentation == ref.pred_segmentation).float().mean() >= 0.999
    errors = rel_err(dict(flow=got.pred_flow), dict(flow=ref.pred_flow))
    assert errors['flow'] <= TOL


def test_export_errors_leave_no_graph(demo, tmp_path, monkeypatch):
    cfg = demo['cfg']
    with pytest.raises(FileNotFoundError, match='does not exist'):
        export_from_config(cfg, str(tmp_path / 'missing.pth'), str(tmp_path / 'a'))
    bad = cfg.copy()
    bad.model = dict(cfg.model, bev_encoder=dict(
        cfg.model.bev_encoder, layer_cfg=dict(cross_attn_cfg=dict(type='SomeAttention'))))
    with pytest.raises(ExportError, match='no exportable form'):
        export_model_cfg(bad.model)
    with pytest.raises(ExportError, match='opset'):
        export_from_config(cfg, demo['model'], str(tmp_path / 'b'), opset=16)

    def broken(*args, **kwargs):
        raise RuntimeError('unsupported operator aten::something')
    monkeypatch.setattr(torch.onnx, 'export', broken)
    out = tmp_path / 'c'
    with pytest.raises(ExportError, match='full.onnx failed: RuntimeError: unsupported'):
        export_from_config(cfg, demo['model'], str(out))
    assert os.listdir(out) == []  # neither the graph nor its temporary file nor graphs.json


def test_backend_errors(tmp_path):
    with pytest.raises(BackendError, match='graphs.json missing'):
        build_backend('onnxruntime', str(tmp_path))
    with pytest.raises(ValueError, match='unknown backend'):
        build_backend('tensorrt', str(tmp_path))


def test_export_tool_cli(demo, tmp_path, capsys):
    """The tool's own export is the fixture's streaming split (tests/test_deployment/
    conftest.py); here its output files and its error for a missing checkpoint."""
    assert sorted(os.listdir(demo['dirs']['streaming'])) == [
        'bev.onnx', 'graphs.json', 'image_encoder.onnx']
    main = load_tool('deployment/export_onnx').main
    out = tmp_path / 'graphs'
    assert main([DEMO_CFG, str(tmp_path / 'nope.pth'), '--out', str(out)]) == 1
    assert 'checkpoint file' in capsys.readouterr().err and not out.exists()
    assert main(['no/such/config.py', 'none', '--out', str(out)]) == 1
    assert 'config file' in capsys.readouterr().err and not out.exists()


def test_export_tool_dense_camera_plan(demo, tmp_path):
    """--camera-plan dense: no pair bound in the manifest or the graph, the eager outputs."""
    out = tmp_path / 'dense'
    main = load_tool('deployment/export_onnx').main
    assert main([DEMO_CFG, demo['ckpt'], '--out', str(out), '--camera-plan', 'dense',
                 '--cfg-options', *demo['options']]) == 0
    manifest = json.load(open(out / 'graphs.json'))
    assert 'camera_pairs' not in manifest
    assert manifest['graphs']['full']['outputs'] == manifest['outputs']
    ops = {n.op_type for n in onnx.load(str(out / 'full.onnx')).graph.node}
    assert 'TopK' not in ops and 'GridSample' in ops
    errors = rel_err(build_backend('onnxruntime', str(out), 1)(demo['inputs']), demo['ref'])
    assert max(errors.values()) <= TOL, errors


def test_openvino_bf16_backend(demo):
    """--backend openvino-bf16: OpenVINO's bf16 inference precision (f32 on CPUs without native
    bf16): the eager outputs to bf16 accuracy (on the random demo weights about 0.2 of each
    output's std at most, 0.02 on average); an unknown precision is refused."""
    from tgrip.apis import OpenVINOBackend
    runtime = build_backend('openvino-bf16', demo['dirs']['full'], 1)
    assert runtime.precision == 'bf16'
    out = runtime(demo['inputs'])
    for k, ref in demo['ref'].items():
        diff = (out[k] - ref).abs() / ref.std()
        assert float(diff.max()) <= 0.5 and float(diff.mean()) <= 0.05, k
    with pytest.raises(BackendError, match='precision'):
        OpenVINOBackend(demo['dirs']['full'], 1, precision='f16')


def test_openvino_precision_tool(demo, tmp_path):
    """tools/analysis_tools/openvino_precision.py on the demo's streaming graphs: both
    precisions timed per graph, the bf16 error per output, the JSON written."""
    out = tmp_path / 'precision.json'
    result = load_tool('analysis_tools/openvino_precision').main(
        [demo['dirs']['streaming'], '--rounds', '1', '--out', str(out)])
    assert json.load(open(out)) == json.loads(json.dumps(result))
    for backend in ('openvino', 'openvino-bf16'):
        assert set(result['median_s'][backend]) == {'image_encoder', 'bev'}
        assert all(t > 0 for t in result['median_s'][backend].values())
    assert set(result['bf16_vs_f32']) == set(demo['ref'])
    assert all(e['mean'] <= 0.05 for e in result['bf16_vs_f32'].values())
