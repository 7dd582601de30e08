"""tools/analysis_tools/demo_seeds.py: the per-seed table's statistics and argument checks (the
training itself is what tools/train.py and tools/test.py do, tested with them; a full run takes
minutes per seed and is stored under docs/benchmarks/)."""
import statistics

import pytest

from fixtures.tools import load_tool


def test_summary_is_the_mean_and_sample_spread_of_the_seeds():
    tool = load_tool('analysis_tools/demo_seeds')
    per_seed = {  # the metrics are fractions, as tools/test.py returns them
        0: dict(stage1={'bev/iou': 0.40, 'bev/vpq': 0.10},
                stage2={'bev/iou': 0.42, 'bev/vpq': 0.09, 'sem/top1': 0.60, 'sem/top1_bus': 0.90}),
        1: dict(stage1={'bev/iou': 0.38, 'bev/vpq': 0.12},
                stage2={'bev/iou': 0.41, 'bev/vpq': 0.15, 'sem/top1': 0.70, 'sem/top1_bus': 0.80}),
        2: dict(stage1={'bev/iou': 0.39, 'bev/vpq': 0.08},
                stage2={'bev/iou': 0.37, 'bev/vpq': 0.09, 'sem/top1': 0.65, 'sem/top1_bus': 0.85}),
    }
    summary = tool.summarise(per_seed)
    assert summary['stage1 bev/iou']['mean'] == pytest.approx(0.39)
    assert summary['stage1 bev/iou']['std'] == pytest.approx(0.01)
    diffs = [0.09 - 0.10, 0.15 - 0.12, 0.09 - 0.08]
    assert summary['stage2 - stage1 bev/vpq']['mean'] == pytest.approx(statistics.mean(diffs))
    assert summary['stage2 - stage1 bev/vpq']['std'] == pytest.approx(statistics.stdev(diffs))
    assert summary['stage2 sem/top1_bus']['mean'] == pytest.approx(0.85)
    assert summary['stage2 sem/top1_bus']['std'] == pytest.approx(0.05)
    table = tool.format_tables(per_seed, summary)  # in %
    assert '| 1 | 38.00 | 12.00 | 41.00 | 15.00 | 70.00 |' in table
    assert '| stage2 - stage1 bev/iou | 1.00 |' in table


def test_a_seed_twice_is_refused():
    tool = load_tool('analysis_tools/demo_seeds')
    with pytest.raises(SystemExit):
        tool.parse_args(['--seeds', '1', '1'])


def test_a_stored_run_prints_its_tables_again(tmp_path, capsys):
    import json
    tool = load_tool('analysis_tools/demo_seeds')
    per_seed = {'0': dict(stage1={'bev/iou': 0.5, 'bev/vpq': 0.2},
                          stage2={'bev/iou': 0.6, 'bev/vpq': 0.25})}
    stored = tmp_path / 'seeds.json'
    stored.write_text(json.dumps(dict(per_seed=per_seed, summary=tool.summarise(per_seed))))
    tool.main(['--from-json', str(stored)])
    assert '| 0 | 50.00 | 20.00 | 60.00 | 25.00 | nan |' in capsys.readouterr().out


def test_the_control_gives_stage_2_against_the_same_training_without_the_head():
    tool = load_tool('analysis_tools/demo_seeds')
    per_seed = {
        0: dict(stage1={'bev/iou': 0.20, 'bev/vpq': 0.01},
                stage2={'bev/iou': 0.30, 'bev/vpq': 0.05, 'sem/top1': 0.6},
                control={'bev/iou': 0.28, 'bev/vpq': 0.06}),
        1: dict(stage1={'bev/iou': 0.10, 'bev/vpq': 0.02},
                stage2={'bev/iou': 0.25, 'bev/vpq': 0.03, 'sem/top1': 0.5},
                control={'bev/iou': 0.21, 'bev/vpq': 0.01}),
    }
    summary = tool.summarise(per_seed)
    assert summary['control bev/iou']['mean'] == pytest.approx(0.245)
    diffs = [0.30 - 0.28, 0.25 - 0.21]
    assert summary['stage2 - control bev/iou']['mean'] == pytest.approx(statistics.mean(diffs))
    assert summary['stage2 - control bev/iou']['std'] == pytest.approx(statistics.stdev(diffs))
    assert summary['stage2 - stage1 bev/vpq']['mean'] == pytest.approx(0.025)
    table = tool.format_tables(per_seed, summary)
    assert '| 1 | 10.00 | 2.00 | 25.00 | 3.00 | 50.00 | 21.00 | 1.00 |' in table
    assert table.splitlines()[1] == '|---' * 8 + '|'
    # a run without the control (a file stored before it) has no control rows
    del per_seed[0]['control']
    assert not any('control' in k for k in tool.summarise(per_seed))


def test_the_control_config_is_stage_2_without_the_head():
    import os.path as osp

    from conftest import REPO_ROOT
    from tgrip.utils import load_config
    tgrip, control = (load_config(osp.join(REPO_ROOT, 'configs', 'demo', name)) for name in
                      ('demo_tgrip.py', 'demo_tgrip_no_head.py'))
    assert control.model.semantic_head is None and tgrip.model.semantic_head is not None
    assert control.model.test_cfg.semantic is False
    for key in ('backbone', 'neck', 'bev_encoder', 'temporal', 'head', 'frozen_modules',
                'loss_weighting', 'postprocess', 'history_no_grad'):
        assert control.model.get(key) == tgrip.model.get(key), key
    for key in ('optim_wrapper', 'param_scheduler', 'train_cfg', 'load_from', 'stage1_config',
                'randomness', 'val_dataloader'):
        assert control.get(key) == tgrip.get(key), key
    no_targets = [t for t in tgrip.train_dataloader.dataset.pipeline
                  if t['type'] != 'LoadSemanticTargets']
    assert control.train_dataloader.dataset.pipeline == no_targets
    assert [m.type for m in control.test_evaluator] == ['BEVInstanceMetric']
