"""tools/demo.py: every step's command parses with its tool's own parser (the demo cannot drift
from the tools' command lines), finished steps are skipped, a failing step stops the demo with
its name, and two steps never start in the same second (mmengine names a run by it)."""
import os.path as osp
import time
from types import SimpleNamespace

import pytest

from conftest import REPO_ROOT
from fixtures.tools import load_tool


@pytest.fixture
def demo(monkeypatch):
    monkeypatch.chdir(REPO_ROOT)  # the demo configs name data/ and work_dirs/ from here
    return load_tool('demo')


def test_every_step_parses_with_its_tool(demo, tmp_path, monkeypatch):
    best = tmp_path / 'best_bev_vpq_epoch_4.pth'
    best.write_bytes(b'')
    monkeypatch.setattr(demo, 'TGRIP_DIR', str(tmp_path))
    args = demo.parse_args(['--data-root', str(tmp_path / 'demo'), '--prompts', 'a truck',
                            'bus', '--query-index', '2'])
    steps = demo.demo_steps(args)
    titles = [s[0] for s in steps]
    assert titles == ['data', 'infos', 'semantic cache', 'stage 1 training', 'stage 2 training',
                      'stage 1 test', 'stage 2 test', 'pictures', 'query "a truck"',
                      'query "bus"']
    seen = {}
    for title, tool, argv, skip in steps:
        argv = argv() if callable(argv) else argv
        parsed = load_tool(tool).parse_args(argv)  # raises SystemExit on a wrong option
        seen[title] = (argv, parsed)
        assert skip is None  # nothing built under tmp_path yet
    # the steps after stage 2 read the newest best checkpoint, found when they start
    assert seen['stage 2 test'][1].checkpoint == str(best)
    assert seen['query "a truck"'][1].prompt == 'a truck'
    assert seen['query "a truck"'][1].out.endswith('query_a_truck.png')
    assert seen['query "bus"'][1].index == 2
    assert seen['data'][1].out == str(tmp_path / 'demo')
    assert seen['stage 1 training'][1].resume == 'auto'
    # infos present: that step is skipped
    (tmp_path / 'demo').mkdir()
    (tmp_path / 'demo' / 'tgrip_infos_val.pkl').write_bytes(b'')
    skips = {s[0]: s[3] for s in demo.demo_steps(args)}
    assert 'exists' in skips['infos'] and skips['data'] is None


def test_no_checkpoint_names_the_stage(demo, tmp_path, monkeypatch):
    monkeypatch.setattr(demo, 'TGRIP_DIR', str(tmp_path))
    steps = {s[0]: s[2] for s in demo.demo_steps(demo.parse_args([]))}
    with pytest.raises(FileNotFoundError, match='did stage 2 finish'):
        steps['stage 2 test']()


def test_failing_step_stops_with_its_name(demo, capsys, tmp_path):
    # a wrong option: the tool's argparse exits 2, the demo stops naming the step and tool
    with pytest.raises(SystemExit, match=r"step 'stage 1 test' \(tools/test.py\) failed with "
                                         r'exit code 2'):
        demo.run_step(6, 10, 'stage 1 test', 'test', ['--no-such-option'])
    assert '== [6/10] stage 1 test: python tools/test.py --no-such-option' in \
        capsys.readouterr().out
    # make_demo_data returns 2 for a dataroot made with other arguments: the demo stops there
    (tmp_path / 'tgrip_demo_args.json').write_text('{"format": 1, "scenes": 3}')
    (tmp_path / 'v1.0-mini').mkdir()
    (tmp_path / 'v1.0-mini' / 'scene.json').write_text('[]')
    with pytest.raises(SystemExit, match=r"step 'data' .* exit code 2"):
        demo.run_step(1, 10, 'data', 'make_demo_data', ['--out', str(tmp_path), '--scenes', '7',
                                                         '--skip-existing'])


@pytest.mark.parametrize('returned,ok', [('query_truck.png', True), (object(), True),
                                         (None, True), (0, True), (False, True), (3, False)])
def test_what_a_tool_returns(demo, monkeypatch, returned, ok):
    """A tool's main returns an exit code or what it made (runner, metrics, a path): only a
    non-zero int is a failure."""
    monkeypatch.setattr(demo, 'load_tool', lambda name: SimpleNamespace(main=lambda a: returned))
    if ok:
        assert demo.run_step(1, 1, 'step', 'fake', []) >= 0
    else:
        with pytest.raises(SystemExit, match='exit code 3'):
            demo.run_step(1, 1, 'step', 'fake', [])


def test_steps_start_in_different_seconds(demo, monkeypatch):
    clock = {'now': 100.3, 'slept': 0.0}

    def sleep(seconds):
        clock['now'] += seconds
        clock['slept'] += seconds

    monkeypatch.setattr(demo.time, 'time', lambda: clock['now'])
    monkeypatch.setattr(demo.time, 'sleep', sleep)
    demo.wait_for_next_second(100.1)  # the previous step started in this second: wait
    assert int(clock['now']) == 101 and 0.6 <= clock['slept'] <= 0.8
    clock['slept'] = 0.0
    demo.wait_for_next_second(99.9)  # an earlier second: go at once
    assert clock['slept'] == 0.0


def test_must_run_from_the_repository_root(tmp_path, monkeypatch):
    demo = load_tool('demo')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match='run from the repository root'):
        demo.main([])
    assert not osp.exists(tmp_path / 'work_dirs')


def test_validation_and_test_scenes_are_held_out_and_apart(demo):
    """Honest selection: the demo's validation scene (checkpoint selection, settings) and its
    test scene (the table) are two different scenes of the val infos that the data step makes,
    and neither is trained on."""
    from tgrip.datasets.synthetic import split_scene_names
    from tgrip.utils import load_config
    made = split_scene_names(demo.SCENES)
    argv = demo.demo_steps(demo.parse_args([]))[0][2]
    assert argv[argv.index('--scenes') + 1] == str(demo.SCENES)
    for config in (demo.BASELINE, demo.TGRIP):
        cfg = load_config(config)
        val, test = cfg.val_dataloader.dataset.scenes, cfg.test_dataloader.dataset.scenes
        assert len(val) == len(test) == 1 and set(val).isdisjoint(test), config
        assert set(val) | set(test) <= set(made['val']), config
        assert cfg.val_dataloader.dataset.ann_file == cfg.test_dataloader.dataset.ann_file == \
            'tgrip_infos_val.pkl'
        assert not (set(val) | set(test)) & set(made['train'])
    # stage 1 hands on the checkpoint chosen on the validation scene
    (hook, ) = [h for h in load_config(demo.BASELINE).custom_hooks
                if h['type'] == 'StageCheckpointHook']
    assert hook.get('source', 'best') == 'best'
