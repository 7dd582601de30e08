"""StreamingPredictor: frame-by-frame predictions equal the full-window forward of the same
window over a whole demo scene (warm-up included), and its state resets; init_model loads
weights-only."""
import copy
import os.path as osp

import numpy as np
import pytest
import torch
from mmengine.config import Config

from conftest import REPO_ROOT
from tgrip.apis import StreamingPredictor, init_model, load_model_weights, scene_frame_infos
from tgrip.utils import UnsafeCheckpointError, resolve_config_refs

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
# max |logit difference| streaming vs full window (the model is built with
# img_feats_per_frame: its eval forward computes image features frame by frame, so in practice
# the two agree bit for bit)
TOL = 1e-5


@pytest.fixture(scope='module')
def model_and_frames(demo_dataroot):
    cfg = resolve_config_refs(Config.fromfile(DEMO_CFG))
    for split in ('train', 'val', 'test'):
        cfg[f'{split}_dataloader'].dataset.data_root = demo_dataroot + '/'
    cfg.model.img_feats_per_frame = True
    torch.manual_seed(0)
    model = init_model(cfg, None, 'cpu')
    frames = scene_frame_infos(cfg, None, split='val')
    return model, frames


def full_window(predictor, infos):
    """The reference: the pipeline on the whole window, then the model's own forward."""
    inputs = predictor.window_inputs(infos)
    with torch.no_grad():
        outputs = predictor.model._forward(inputs, with_semantic=False)
        sample = predictor.model.predict(inputs)[0]
    return outputs, sample


def test_stream_equals_full_window_over_a_scene(model_and_frames, demo_dataroot):
    model, frames = model_and_frames
    scene = frames[0]['scene_name']
    frames = [f for f in frames if f['scene_name'] == scene]
    assert len(frames) >= 5
    predictor = StreamingPredictor(model)  # warm-up by repetition
    seen = []
    for k, info in enumerate(frames):
        result = predictor(info)
        seen.append(info)
        # the window: the last 3 frames, the oldest repeated while fewer have been seen
        window = ([seen[0]] * 2 + seen)[-3:]
        assert result.window_tokens == [w['token'] for w in window]
        assert result.num_real_frames == min(k + 1, 3)
        assert result.reset == (k == 0) and predictor.num_cached == min(k + 1, 2)
        ref_out, ref_sample = full_window(predictor, window)
        for name, value in ref_out.items():
            diff = (value - result.outputs[name]).abs().max().item()
            assert diff <= TOL, (k, name, diff)
        pred = result.data_sample
        assert torch.equal(pred.pred_instance, ref_sample.pred_instance), k
        assert torch.equal(pred.pred_segmentation, ref_sample.pred_segmentation), k
        assert pred.token == info['token'] and pred.pred_instance.shape[0] == 6
    assert int(pred.pred_instance.max()) > 0  # the comparison is not between empty maps


def test_the_predictor_asks_for_frame_features_and_leaves_the_model_alone(model_and_frames,
                                                                          monkeypatch):
    """The predictor asks ``extract_img_feats(..., per_frame=True)`` and sets nothing on the
    model; per_frame=True is one backbone call per frame (a window's features equal its
    frames' own), the default follows ``img_feats_per_frame`` in eval mode only."""
    model, frames = model_and_frames
    before = {k: v for k, v in vars(model).items() if not k.startswith('_')}
    predictor = StreamingPredictor(model)
    assert {k: v for k, v in vars(model).items() if not k.startswith('_')} == before
    asked = []
    extract = model.extract_img_feats
    monkeypatch.setattr(model, 'extract_img_feats',
                        lambda imgs, per_frame=None: asked.append(per_frame) or
                        extract(imgs, per_frame))
    predictor(frames[0])
    assert asked == [True]
    monkeypatch.undo()
    imgs = predictor.window_inputs(frames[:3])['imgs']
    calls = []
    trained = copy.deepcopy(model).train()  # its batch norms may update their statistics
    hooks = [m.backbone.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
             for m in (model, trained)]
    try:
        with torch.no_grad():
            window = model.extract_img_feats(imgs, per_frame=True)
            frame = [model.extract_img_feats(imgs[:, t:t + 1]) for t in range(3)]
            default = model.extract_img_feats(imgs)  # eval, img_feats_per_frame: per frame
            assert calls == [6] * 9  # 3 frames of 6 images, three times
            calls.clear()
            model.extract_img_feats(imgs, per_frame=False)
            # training: never per frame; the demo model (history_no_grad) calls the backbone
            # once for the past frames and once for the present one
            trained.extract_img_feats(imgs)
    finally:
        for hook in hooks:
            hook.remove()
    assert trained.history_no_grad and calls == [18, 12, 6]
    for w, d, f in zip(window, default, zip(*frame)):
        assert torch.equal(w, torch.cat(f, 1)) and torch.equal(w, d)


def test_frame_pipeline_matches_the_dataset(model_and_frames):
    """The full-window reference is the dataset's own window (images, calibration, poses)."""
    from tgrip.registry import DATASETS
    model, _ = model_and_frames
    predictor = StreamingPredictor(model)
    dataset = DATASETS.build(model.cfg.test_dataloader.dataset)
    item = dataset[0]
    packed = predictor.pack_window(dataset.get_data_info(0)['input_infos'])
    for key, value in item['inputs'].items():
        assert torch.equal(value, packed['inputs'][key]), key


def test_wait_warmup_and_resets(model_and_frames):
    model, frames = model_and_frames
    scene = frames[0]['scene_name']
    first = [f for f in frames if f['scene_name'] == scene][:4]
    waiting = StreamingPredictor(model, warmup='wait', max_gap_s=0.75)
    repeating = StreamingPredictor(model)
    results = [waiting(f) for f in first]
    assert results[0] is None and results[1] is None
    for f in first[:3]:
        ref = repeating(f)
    assert results[2].window_tokens == [f['token'] for f in first[:3]]
    assert torch.equal(results[2].outputs['segmentation'], ref.outputs['segmentation'])

    # a gap larger than max_gap_s resets (and, in 'wait' mode, waits again)
    late = copy.deepcopy(first[3])
    late['timestamp'] = first[3]['timestamp'] + 1_000_000  # 1 s after the last frame fed
    assert waiting(late) is None and waiting.num_cached == 1
    # a step of 0.5 s is the next frame; time going backwards resets
    gap = StreamingPredictor(model, max_gap_s=0.75)
    gap(first[0])
    nxt = gap(first[1])
    assert not nxt.reset and nxt.num_real_frames == 2
    back = gap(first[0])
    assert back.reset and 'not increasing' in back.reset_reason
    assert back.window_tokens == [first[0]['token']] * 3
    # a new scene resets
    other = next(f for f in frames if f['scene_name'] != scene) if any(
        f['scene_name'] != scene for f in frames) else dict(first[1], scene_token='another')
    new = gap(other)
    assert new.reset and new.reset_reason == 'scene change' and new.num_real_frames == 1
    gap.reset()
    assert gap.num_cached == 0 and gap(first[0]).reset_reason == 'start'
    with pytest.raises(ValueError, match='warmup'):
        StreamingPredictor(model, warmup='pad')


def test_init_model_loads_weights_only(tmp_path, model_and_frames):
    from mmengine.logging import HistoryBuffer
    model, _ = model_and_frames
    torch.manual_seed(1)
    other = init_model(model.cfg, None, 'cpu')
    key = 'bev_encoder.bev_queries'
    assert not torch.equal(other.state_dict()[key], model.state_dict()[key])
    # an exported checkpoint: numpy scalars and the config text in the meta
    path = tmp_path / 'ckpt.pth'
    torch.save(dict(state_dict=model.state_dict(), meta=dict(
        epoch=np.int64(3), seed=np.float64(0.5), cfg=model.cfg.pretty_text)), path)
    loaded = init_model(model.cfg, str(path), 'cpu')
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    # a training checkpoint of an older version (its message hub pickled HistoryBuffer objects)
    # loads through the safe loader's inert stand-ins, weights intact
    buf = HistoryBuffer()
    buf.update(1.5)
    train = tmp_path / 'train.pth'
    torch.save(dict(state_dict=model.state_dict(), message_hub=dict(log_scalars=dict(x=buf))),
               train)
    load_model_weights(other, str(train))
    assert torch.equal(other.state_dict()[key], model.state_dict()[key])
    # anything that would run code is refused, naming the file
    evil = tmp_path / 'evil.pth'
    torch.save(dict(state_dict=model.state_dict(), meta=dict(cls=Config)), evil)
    with pytest.raises(UnsafeCheckpointError, match='evil.pth'):
        load_model_weights(other, str(evil))
    with pytest.raises(FileNotFoundError, match='missing.pth'):
        init_model(model.cfg, str(tmp_path / 'missing.pth'))
    # a checkpoint of another model is refused with the keys named
    bad = tmp_path / 'bad.pth'
    torch.save(dict(state_dict={'foo.weight': torch.zeros(1)}), bad)
    with pytest.raises(KeyError, match='foo.weight'):
        load_model_weights(other, str(bad))


def test_stream_equals_full_window_with_the_cpu_inference_rewrites(model_and_frames):
    """optimize_for_inference with fold_bn (batch norms folded into their convolutions),
    winograd (NNPACK 3x3 convolutions) and fast_gelu on both paths: streaming still equals the
    full window (both treat every image of a batch alone), while the outputs differ from the
    plain model's (they really ran)."""
    from tgrip.apis import optimize_for_inference
    model, frames = model_and_frames
    # the demo backbone (EfficientViT-B) has no GELU: fast_gelu is a no-op here
    fast = optimize_for_inference(copy.deepcopy(model), fold_bn=True, winograd=True,
                                  fast_gelu=True)
    assert fast.inference_optimizations['fold_bn'] and fast.inference_optimizations['winograd']
    scene = frames[0]['scene_name']
    frames = [f for f in frames if f['scene_name'] == scene][:5]
    predictor, plain = StreamingPredictor(fast), StreamingPredictor(model)
    for info in frames:
        result, reference = predictor(info), plain(info)
        ref_out, ref_sample = full_window(predictor, result_window(frames, info))
        for name, value in ref_out.items():
            assert (value - result.outputs[name]).abs().max().item() <= TOL, name
            assert not torch.equal(result.outputs[name], reference.outputs[name]), name
        assert torch.equal(result.data_sample.pred_instance, ref_sample.pred_instance)


def result_window(frames, info):
    """The 3-frame window ending at ``info``, the first frame repeated at the start."""
    k = frames.index(info)
    return ([frames[0]] * 2 + frames[:k + 1])[-3:]
