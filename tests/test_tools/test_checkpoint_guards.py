"""The tools refuse checkpoints that could run code or do not fit the model, grid or teacher.

tools/test.py and tools/train.py (``--resume``, ``load_from``) are called in-process (their
``main(argv)``) on the tiny TGRIP config and the conftest dataroot, or on the toy config.
"""
import os
import os.path as osp

import pytest
import torch

from conftest import REPO_ROOT
from tests.fixtures.checkpoints import malicious_checkpoint
from tests.fixtures.tools import load_tool
from tgrip.utils.checkpoint import CheckpointMismatchError, UnsafeCheckpointError

TINY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
TINY_STAGE2 = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_stage2.py')
TOY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'toy_train.py')
LOADERS = ('train_dataloader', 'val_dataloader', 'test_dataloader')


def data_options(root):
    return [f'{loader}.dataset.data_root={root}' for loader in LOADERS]


def grid_options(half, cell):
    """Another extent with the same number of cells (same tensor shapes) as the tiny config:
    the top-level range, which reaches the datasets and the model."""
    grid = f'({-half},{half},{cell})'
    return [f'bev_grid.xbound={grid}', f'bev_grid.ybound={grid}']


def save_model_checkpoint(config, path, options):
    """A checkpoint of the config's freshly built model, as the guard hook records it."""
    from mmengine.config import DictAction  # noqa: F401  (the tools' parser)
    from mmengine.registry import init_default_scope

    from tgrip.engine.hooks.checkpoint_guard_hook import checkpoint_identity
    from tgrip.registry import MODELS
    from tgrip.utils import load_config, register_all_modules
    args = load_tool('test').parse_args([config, config, '--cfg-options', *options])
    register_all_modules(init_default_scope=False)
    cfg = load_config(config, args.cfg_options)
    init_default_scope('tgrip')
    model = MODELS.build(cfg.model)
    torch.save(dict(meta=dict(tgrip=checkpoint_identity(model, cfg)),
                    state_dict=model.state_dict()), str(path))
    return model


def run_test_tool(config, ckpt, work_dir, options):
    return load_tool('test').main([config, str(ckpt), '--work-dir', str(work_dir),
                                   '--cfg-options', *options])


def test_malicious_checkpoint_refused_by_every_entry_point(tmp_path, demo_dataroot):
    marker = tmp_path / 'code_ran'
    evil = malicious_checkpoint(tmp_path / 'evil.pth', marker)
    with pytest.raises(UnsafeCheckpointError, match='evil.pth'):
        run_test_tool(TINY, evil, tmp_path / 'test', data_options(demo_dataroot))
    train = load_tool('train')
    with pytest.raises(UnsafeCheckpointError, match='evil.pth'):
        train.main([TOY, '--work-dir', str(tmp_path / 'resume'), '--resume', evil])
    with pytest.raises(UnsafeCheckpointError, match='evil.pth'):
        train.main([TOY, '--work-dir', str(tmp_path / 'load'), '--cfg-options',
                    f'load_from={evil}'])
    assert not marker.exists()


def test_wrong_weights_are_refused_and_right_ones_evaluated(tmp_path, demo_dataroot):
    opts = data_options(demo_dataroot)
    good = tmp_path / 'good.pth'
    model = save_model_checkpoint(TINY, good, opts)
    metrics = run_test_tool(TINY, good, tmp_path / 'ok', opts)
    assert 'bev/vpq' in metrics

    foreign = tmp_path / 'torchvision.pth'  # another network's weights, as a bare state dict
    torch.save({'conv1.weight': torch.zeros(64, 3, 7, 7), 'fc.weight': torch.zeros(1000, 512)},
               str(foreign))
    empty = tmp_path / 'empty.pth'
    torch.save(dict(state_dict={}), str(empty))
    n = len(model.state_dict())
    for path in (foreign, empty):
        with pytest.raises(CheckpointMismatchError) as err:
            run_test_tool(TINY, path, tmp_path / 'bad', opts)
        assert str(path) in str(err.value) and f'covers 0 of the model\'s {n}' in str(err.value)

    # a stage-1 checkpoint (no semantic head) initialises stage 2 and tests a stage-2 config
    # (head absent: tolerated); the grid is the same
    stage2_opts = opts + grid_options(20.0, 1.0) + [
        f'semantic_cache.root={tmp_path / "no_cache"}']
    metrics = run_test_tool(TINY_STAGE2, good, tmp_path / 'ok2', stage2_opts)
    assert 'bev/vpq' in metrics


def test_grid_and_teacher_recorded_and_checked(tmp_path, demo_dataroot):
    opts = data_options(demo_dataroot)
    ckpt = tmp_path / 'grid20.pth'
    save_model_checkpoint(TINY, ckpt, opts)  # +-20 m, 1 m cells (40 x 40)
    with pytest.raises(CheckpointMismatchError) as err:  # +-40 m, 2 m cells: same shapes
        run_test_tool(TINY, ckpt, tmp_path / 'g', opts + grid_options(40.0, 2.0))
    msg = str(err.value)
    assert 'grid20.pth' in msg and '-20.0, 20.0, 1.0' in msg and '-40.0, 40.0, 2.0' in msg

    stage2_opts = opts + grid_options(20.0, 1.0) + [
        f'semantic_cache.root={tmp_path / "no_cache"}']
    ckpt2 = tmp_path / 'teacher0.pth'
    save_model_checkpoint(TINY_STAGE2, ckpt2, stage2_opts)
    with pytest.raises(CheckpointMismatchError) as err:
        run_test_tool(TINY_STAGE2, ckpt2, tmp_path / 't',
                      stage2_opts + ['semantic_teacher.init_seed=1'])
    msg = str(err.value)
    assert 'teacher0.pth' in msg and 'semantic teacher' in msg
    assert msg.count('tgrip-tiny-random') >= 2  # both identities named


class _GridModel(torch.nn.Module):
    """A model with a BEV grid and a (training-only) semantic head."""

    def __init__(self, grid):
        super().__init__()
        self.bev_grid = grid
        self.encoder = torch.nn.Linear(2, 2)
        self.semantic_head = torch.nn.Linear(2, 3)


class _Runner:
    def __init__(self, model, load_from, resume):
        from mmengine.config import Config
        from mmengine.logging import MMLogger
        self.model, self._load_from, self._resume = model, load_from, resume
        self.cfg = Config(dict())
        self.logger = MMLogger.get_instance('checkpoint_guard_test')


def test_guard_hook_on_load_from_and_resume():
    """load_from tolerates a missing semantic head (stage 1 -> stage 2); --resume does not; both
    refuse another grid, naming both."""
    from tgrip.engine.hooks.checkpoint_guard_hook import CheckpointGuardHook
    grid = dict(xbound=(-20.0, 20.0, 1.0), ybound=(-20.0, 20.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    model = _GridModel(grid)
    hook = CheckpointGuardHook()
    saved = dict(meta={}, state_dict={k: v for k, v in model.state_dict().items()
                                      if not k.startswith('semantic_head.')})
    hook.before_save_checkpoint(_Runner(model, None, False), saved)
    assert saved['meta']['tgrip']['bev_grid'] == {k: list(v) for k, v in grid.items()}
    hook.after_load_checkpoint(_Runner(model, 'stage1.pth', False), saved)
    with pytest.raises(CheckpointMismatchError, match='semantic_head.weight'):
        hook.after_load_checkpoint(_Runner(model, 'epoch_3.pth', True), saved)
    other = _GridModel(dict(grid, xbound=(-40.0, 40.0, 2.0), ybound=(-40.0, 40.0, 2.0)))
    for resume in (False, True):
        with pytest.raises(CheckpointMismatchError, match=r'stage1.pth.*-20.0, 20.0, 1.0.*'
                                                          r'-40.0, 40.0, 2.0'):
            hook.after_load_checkpoint(_Runner(other, 'stage1.pth', resume), saved)


def test_training_writes_weights_only_checkpoints_atomically(tmp_path):
    import zipfile

    from tgrip.utils.checkpoint import safe_torch_load
    work = tmp_path / 'toy'
    load_tool('train').main([TOY, '--work-dir', str(work)])
    for name in ('iter_2.pth', 'iter_4.pth'):
        with zipfile.ZipFile(work / name) as z:
            data = z.read(next(n for n in z.namelist() if n.endswith('data.pkl')))
        assert b'getattr' not in data and b'HistoryBuffer' not in data, name
        ckpt = safe_torch_load(str(work / name))
        assert ckpt['meta']['tgrip'] == dict(bev_grid=None, teacher=None, embed_dim=None)
    assert not [n for n in os.listdir(work) if '.tmp-' in n]


def test_stage_checkpoint_hook_publishes_best_or_last(tmp_path):
    """source='best' publishes the checkpoint CheckpointHook selected, source='last' the final
    weights; both without the training-only semantic head."""
    from mmengine.logging import MessageHub

    from tgrip.engine.hooks.stage_checkpoint_hook import StageCheckpointHook
    from tgrip.utils.checkpoint import atomic_torch_save, safe_torch_load
    grid = dict(xbound=(-20.0, 20.0, 1.0), ybound=(-20.0, 20.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    model = _GridModel(grid)
    earlier = {k: torch.full_like(v, 7.0) for k, v in model.state_dict().items()}
    best = tmp_path / 'best_bev_vpq_epoch_3.pth'
    atomic_torch_save(dict(meta={}, state_dict=earlier), str(best))
    runner = _Runner(model, None, False)
    runner.work_dir, runner.epoch, runner.iter = str(tmp_path), 6, 108
    runner.experiment_name = 'stage_hook_test'
    runner.message_hub = MessageHub.get_instance('stage_hook_test')
    runner.message_hub.update_info('best_ckpt', str(best))
    for source, want in (('best', earlier), ('last', model.state_dict())):
        StageCheckpointHook(f'{source}.pth', source=source).after_train(runner)
        saved = safe_torch_load(str(tmp_path / f'{source}.pth'))
        assert set(saved['state_dict']) == {'encoder.weight', 'encoder.bias'}, source
        for k, v in saved['state_dict'].items():
            assert torch.equal(v, want[k]), (source, k)
    assert not torch.equal(earlier['encoder.weight'], model.state_dict()['encoder.weight'])
