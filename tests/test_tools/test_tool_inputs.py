"""The tools' command lines: no abbreviations, unknown --cfg-options keys refused, --resume auto
over broken checkpoints, file names from the data kept inside the output folder."""
import ast
import glob
import os
import os.path as osp
import pickle
import subprocess
import sys

import pytest

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool
from tgrip.utils import load_config
from tgrip.utils.checkpoint import CheckpointReadError
from tgrip.utils.config_loading import UnknownConfigKeyError

TOY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'toy_train.py')
TINY = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
DEMO_TGRIP = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')


def test_no_abbreviated_options():
    with pytest.raises(SystemExit):
        load_tool('train').parse_args([TOY, '--resu'])  # not --resume
    assert load_tool('train').parse_args([TOY, '--resume']).resume == 'auto'
    with pytest.raises(SystemExit):
        load_tool('test').parse_args([TINY, 'x.pth', '--show', 'pics'])  # not --show-dir
    with pytest.raises(SystemExit):
        load_tool('visualize').parse_args([TINY, 'none', '--out', 'pics'])  # not --out-dir


def test_every_tool_parser_refuses_abbreviations():
    """Each ArgumentParser(...) under tools/ passes allow_abbrev=False."""
    for path in sorted(glob.glob(osp.join(REPO_ROOT, 'tools', '**', '*.py'), recursive=True)):
        tree = ast.parse(open(path).read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, 'attr', None) == \
                    'ArgumentParser':
                kw = {k.arg: k.value for k in node.keywords}
                assert 'allow_abbrev' in kw and kw['allow_abbrev'].value is False, path


def test_every_tool_imports_process_env_before_torch_loads():
    """Each tool imports tgrip.process_env before any module that can load torch, and the module
    sets OMP_WAIT_POLICY=PASSIVE unless the environment says otherwise."""
    stdlib = set(sys.stdlib_module_names)
    for path in sorted(glob.glob(osp.join(REPO_ROOT, 'tools', '**', '*.py'), recursive=True)):
        names = []
        for node in ast.parse(open(path).read()).body:
            if isinstance(node, ast.Import):
                names += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names.append(node.module or '')
        first = next(n for n in names if n.split('.')[0] not in stdlib)
        assert first == 'tgrip.process_env', f'{path}: first non-stdlib import is {first}'
    code = 'import os, tgrip.process_env, torch; print(os.environ["OMP_WAIT_POLICY"])'
    env = {k: v for k, v in os.environ.items() if k != 'OMP_WAIT_POLICY'}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == 'PASSIVE', out.stderr
    out = subprocess.run([sys.executable, '-c', code], env={**env, 'OMP_WAIT_POLICY': 'ACTIVE'},
                         capture_output=True, text=True)
    assert out.stdout.strip() == 'ACTIVE', out.stderr


def test_process_env_raises_the_malloc_thresholds_unless_told_not_to():
    # a freed 64 MB block stays in the heap once the thresholds are raised, so allocating it
    # again touches pages already mapped; with glibc's defaults it is unmapped on free and every
    # page faults again. Two 576 MB blocks freed side by side leave 1.1 GiB free at the top of
    # the heap: kept too (no trimming), where a 1 GiB trim threshold gave it back to the system
    code = ('import ctypes, resource, sys, tgrip.process_env as pe\n'
            'libc = ctypes.CDLL("libc.so.6"); libc.malloc.restype = ctypes.c_void_p\n'
            'libc.free.argtypes = [ctypes.c_void_p]\n'
            'size = int(sys.argv[1]) << 20\n'
            'def block():\n'
            '    ps = [libc.malloc(size) for _ in range(int(sys.argv[2]))]\n'
            '    [ctypes.memset(p, 1, size) for p in ps]\n'
            '    [libc.free(p) for p in reversed(ps)]\n'
            'block(); r = resource.getrusage(resource.RUSAGE_SELF).ru_minflt; block()\n'
            'print(pe.MALLOC_TUNED, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r)')
    env = {k: v for k, v in os.environ.items() if not k.startswith(('MALLOC_', 'TGRIP_MALLOC'))}
    for size, count in ((64, 1), (576, 2)):
        runs = {}
        for name, extra in (('tuned', {}), ('off', {'TGRIP_MALLOC_TUNING': '0'}),
                            ('glibc env', {'MALLOC_TRIM_THRESHOLD_': '131072'})):
            if size > 64 and name == 'glibc env':
                continue
            out = subprocess.run([sys.executable, '-c', code, str(size), str(count)],
                                 env={**env, **extra}, capture_output=True, text=True)
            assert out.returncode == 0, out.stderr
            tuned, faults = out.stdout.split()
            runs[name] = (tuned, int(faults))
        assert runs['tuned'][0] == 'True' and runs['off'][0] == 'False', runs
        assert runs.get('glibc env', ('False', ))[0] == 'False', runs
        pages = count * (size << 20) // 4096
        assert runs['off'][1] > pages // 2 and runs['tuned'][1] < pages // 10, (size, runs)


@pytest.mark.parametrize('key,nearest', [
    ('semantic_cahce.root', 'semantic_cache'),
    ('semantic_cache.roott', 'semantic_cache.root'),
    ('model.bakbone.out_indices', 'model.backbone'),
    ('train_dataloader.dataset.pipline', 'train_dataloader.dataset.pipeline'),
])
def test_unknown_cfg_options_key_names_the_nearest(key, nearest):
    with pytest.raises(UnknownConfigKeyError) as err:
        load_config(DEMO_TGRIP, {key: 'x'})
    assert f'"{key}"' in str(err.value) and f'did you mean "{nearest}"' in str(err.value)


def test_valid_cfg_options_are_merged():
    cfg = load_config(DEMO_TGRIP, {
        'semantic_cache.root': 'elsewhere',  # existing key
        'train_dataloader.dataset.indices': [0],  # new argument of a registered component
        'train_pipeline.0.decode_scale': 0.25,  # list item by index
        'work_dir': 'w',  # a Runner argument the config does not set
        'default_hooks.visualization.semantic': True,
    })
    assert cfg.semantic_cache.root == 'elsewhere' and cfg.work_dir == 'w'
    assert cfg.train_dataloader.dataset.indices == [0]
    with pytest.raises(UnknownConfigKeyError, match='list of'):
        load_config(DEMO_TGRIP, {'train_pipeline.40.type': 'X'})
    with pytest.raises(UnknownConfigKeyError):  # through the tools too
        load_tool('train').build_cfg(load_tool('train').parse_args(
            [TOY, '--cfg-options', 'optim_wraper.optimizer.lr=1']))


def test_resume_auto_with_only_broken_checkpoints_says_so(tmp_path):
    work = tmp_path / 'work'
    work.mkdir()
    (work / 'iter_2.pth').write_bytes(b'PK\x03\x04' + b'\0' * 100)  # cut off while written
    train = load_tool('train')
    with pytest.raises(CheckpointReadError) as err:
        train.build_cfg(train.parse_args([TOY, '--work-dir', str(work), '--resume']))
    assert 'iter_2.pth' in str(err.value) and 'none can be read' in str(err.value)


def test_visualize_keeps_data_named_files_inside_out_dir(tmp_path, demo_dataroot):
    """A scene called ../../x and a token with slashes write inside --out-dir only."""
    with open(osp.join(demo_dataroot, 'tgrip_infos_val.pkl'), 'rb') as f:
        infos = pickle.load(f)
    for sample in infos['data_list']:
        sample['scene_name'] = '../../x'
        sample['token'] = '../' + sample['token']
    ann = tmp_path / 'infos_evil.pkl'
    with open(ann, 'wb') as f:
        pickle.dump(infos, f)
    out = tmp_path / 'a' / 'b' / 'pics'
    written = load_tool('visualize').main(
        [TINY, 'none', '--out-dir', str(out), '--indices', '0', '--cfg-options',
         f'test_dataloader.dataset.data_root={demo_dataroot}',
         f'test_dataloader.dataset.ann_file={ann}', 'test_dataloader.dataset.scenes=None'])
    assert len(written) == 2  # one PNG, one GIF
    for path in written:
        real = osp.realpath(path)
        assert osp.dirname(real) == osp.realpath(out), path
        assert os.path.isfile(real)
    assert sorted(os.listdir(tmp_path)) == ['a', 'infos_evil.pkl']
    assert sorted(os.listdir(tmp_path / 'a')) == ['b']
