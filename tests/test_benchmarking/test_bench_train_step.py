"""tgrip.benchmarking: one training step with and without activation checkpointing, and the
deformable attention's gather backwards and the past frames without a graph timed in alternation
and the step split into its parts per batch size (demo config, one round)."""
import os.path as osp

from conftest import REPO_ROOT

DEMO_TGRIP = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')
DEMO_BASELINE = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def test_train_step_rows_with_and_without_checkpointing(tmp_path):
    from tgrip.benchmarking import bench_train_step, format_table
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
    from tgrip.benchmarking import bench_gather_backward, format_table
    asked, ran = [], []
    row_sum, backward = gather.weighted_row_sum, wrs.WeightedRowSum.backward
    monkeypatch.setattr(gather, 'weighted_row_sum', lambda *args: asked.append(args[3]) or
                        row_sum(*args))
    monkeypatch.setattr(wrs.WeightedRowSum, 'backward', staticmethod(
        lambda ctx, grad: ran.append(ctx.backward_mode) or backward(ctx, grad)))
    rows = bench_gather_backward(DEMO_BASELINE, repeats=1, device='cpu', cfg_options={
        'test_dataloader.dataset.data_root': f'{tmp_path}/'})
    assert [r['gather'] for r in rows] == [
        'row-sum backward (default)', 'embedding_bag backward',
        'row-sum backward, chunked index_add_ (other devices)']
    # every variant's gathers asked for its backward, once per gather of each of 2 rounds;
    # ours ran for 'auto' and 'chunked' only (the builtin one is F.embedding_bag's), for the
    # present frame's gathers: the demo model runs its 2 past frames without a graph
    per_mode = {mode: asked.count(mode) for mode in ('auto', 'builtin', 'chunked')}
    assert set(asked) == set(per_mode) and len(set(per_mode.values())) == 1
    assert sorted(set(ran)) == ['auto', 'chunked']
    assert ran.count('auto') == ran.count('chunked') == per_mode['auto'] // 3
    assert rows[1]['ratio'] == 1.0 and all(len(r['rounds_ms']) == 1 for r in rows)
    assert 'embedding_bag backward' in format_table(rows)



def test_gather_backward_refuses_a_frozen_bev_encoder(tmp_path):
    """The demo's stage 2 freezes the BEV encoder: nothing to time, said so."""
    import pytest

    from tgrip.benchmarking import bench_gather_backward
    with pytest.raises(ValueError, match='BEV encoder is frozen'):
        bench_gather_backward(DEMO_TGRIP, repeats=1, device='cpu', cfg_options={
            'test_dataloader.dataset.data_root': f'{tmp_path}/'})


def test_history_no_grad_rows_time_the_model_without_and_with_it(tmp_path, monkeypatch):
    """--history-no-grad: the config's model built with history_no_grad False and True (the
    demo model has True) in alternation; the second really runs its past frames without a
    graph (backbone calls recorded, not timed)."""
    import torch

    from tgrip.benchmarking import bench_history_no_grad, format_table
    from tgrip.models import TGRIP
    calls = []
    backbone_neck = TGRIP._backbone_neck

    def recorded(self, imgs):
        calls.append((self.history_no_grad, imgs.shape[1], torch.is_grad_enabled()))
        return backbone_neck(self, imgs)
    monkeypatch.setattr(TGRIP, '_backbone_neck', recorded)
    options = {'test_dataloader.dataset.data_root': f'{tmp_path}/'}
    rows = bench_history_no_grad(DEMO_BASELINE, repeats=1, device='cpu', cfg_options=options)
    assert [r['history'] for r in rows] == ['history_no_grad=False (every frame with a graph)',
                                           'history_no_grad=True']
    # 2 rounds (one warm-up) x (False: 3 frames in one call; True: 2 without grad, then 1)
    assert calls == 2 * [(False, 3, True), (True, 2, False), (True, 1, True)]
    assert rows[0]['ratio'] == 1.0 and all(len(r['rounds_ms']) == 1 for r in rows)
    assert 'past frames: history_no_grad=True' in format_table(rows)


def test_step_breakdown_times_every_part_per_batch_size(tmp_path):
    """--step-breakdown: batch 1 and 2 alternated; the forward split into the network's
    top-level parts (their sum within the forward), the per-window ratio against batch 1."""
    import pytest

    from tgrip.benchmarking import bench_step_breakdown, format_table
    options = {'test_dataloader.dataset.data_root': f'{tmp_path}/'}
    rows = bench_step_breakdown(DEMO_BASELINE, (1, 2), repeats=1, cfg_options=options,
                                device='cpu')
    assert [r['batch_size'] for r in rows] == [1, 2]
    assert [r['img_shape'][0] for r in rows] == [1, 2]  # the batch really holds 2 windows
    for r in rows:
        assert set(r['parts_ms']) == {'backbone', 'neck', 'bev_encoder', 'temporal', 'head'}
        assert all(v > 0 for v in r['parts_ms'].values())
        assert sum(r['parts_ms'].values()) <= r['forward_ms'] + 1.0
        assert r['latency_ms'] == pytest.approx(r['forward_ms'] + r['backward_ms'])
        assert r['per_window_ms'] == pytest.approx(r['latency_ms'] / r['batch_size'])
        assert len(r['rounds_ms']) == 1
    assert rows[0]['per_window_ratio'] == 1.0
    assert rows[1]['per_window_ratio'] == pytest.approx(
        rows[1]['per_window_ms'] / rows[0]['per_window_ms'])
    table = format_table(rows)
    assert 'batch 2' in table and 'bev_encoder' in table
    with pytest.raises(ValueError, match='batch-sizes'):
        bench_step_breakdown(DEMO_BASELINE, (0,), repeats=1, cfg_options=options, device='cpu')
