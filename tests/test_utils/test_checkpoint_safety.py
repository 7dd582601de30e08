"""tgrip.utils.checkpoint: weights-only loads with an allowlist, atomic writes, resume pick-up."""
import os
import pickle
import sys

import numpy as np
import pytest
import torch
from mmengine.logging import HistoryBuffer

from tests.fixtures.checkpoints import malicious_checkpoint
from tgrip.utils.checkpoint import (CheckpointMismatchError, CheckpointReadError,
                                    UnsafeCheckpointError, atomic_save_checkpoint,
                                    atomic_torch_save, check_state_dict_coverage,
                                    checkpoint_problem, find_resumable_checkpoint,
                                    safe_torch_load)


def mmengine_style_checkpoint():
    """What mmengine 0.10's Runner.save_checkpoint hands to its writer (message hub with
    HistoryBuffers, a OneCycle scheduler state with its function, numpy scalars, RNG states)."""
    from mmengine.optim.scheduler import OneCycleLR
    opt = torch.optim.AdamW(torch.nn.Linear(2, 1).parameters(), lr=0.1)
    sched = OneCycleLR(opt, eta_max=0.1, total_steps=10)
    buf = HistoryBuffer()
    for v in (3.0, 1.0, 2.0):
        buf.update(v)
    return dict(
        meta=dict(epoch=2, iter=20, seed=0, dataset_meta=dict(bev_grid=dict(xbound=(-1, 1, .5)))),
        state_dict={'w': torch.arange(3.0)},
        message_hub=dict(log_scalars={'train/loss': buf},
                         runtime_info={'best_score': np.float64(0.25), 'iter': 20},
                         resumed_keys={'train/loss': True, 'best_score': True}),
        optimizer=opt.state_dict(),
        param_schedulers=[sched.state_dict()],
        rng_states=[dict(numpy=np.random.get_state(), torch=torch.get_rng_state())])


def test_malicious_file_is_refused_naming_global_and_file(tmp_path):
    marker = tmp_path / 'marker'
    path = malicious_checkpoint(tmp_path / 'evil.pth', marker)
    with pytest.raises(UnsafeCheckpointError) as err:
        safe_torch_load(path)
    assert path in str(err.value) and 'global io.open' in str(err.value)
    assert not marker.exists()
    # a plain weights_only=False load would have run it: the test file does what it claims
    torch.load(path, weights_only=False)
    assert marker.exists()


class ConverterMeta:
    """A plain class a converter may choose to allow for one load."""

    def __init__(self, name):
        self.name = name


def test_extra_allowed_globals_for_one_load(tmp_path):
    path = str(tmp_path / 'm.pth')
    torch.save({'meta': ConverterMeta('x'), 'w': torch.ones(1)}, path)
    with pytest.raises(UnsafeCheckpointError, match='ConverterMeta'):
        safe_torch_load(path)
    assert safe_torch_load(path, extra_allowed=[ConverterMeta])['meta'].name == 'x'
    name = f'{ConverterMeta.__module__}.ConverterMeta'
    assert safe_torch_load(path, extra_allowed=[(ConverterMeta, name)])['meta'].name == 'x'
    with pytest.raises(UnsafeCheckpointError):  # allowed for that load only
        safe_torch_load(path)


def test_getattr_is_not_allowed_in_general(tmp_path):
    class GetattrPayload:
        def __reduce__(self):  # getattr(<a class>, name): how an attack reaches eval / system
            return (getattr, (torch.nn.Module, 'apply'))
    path = str(tmp_path / 'g.pth')
    torch.save({'x': GetattrPayload()}, path)
    with pytest.raises(UnsafeCheckpointError, match='getattr'):
        safe_torch_load(path)


def test_mmengine_checkpoint_round_trip_needs_no_getattr(tmp_path):
    ckpt = mmengine_style_checkpoint()
    path = str(tmp_path / 'epoch_2.pth')
    atomic_save_checkpoint(ckpt, path)
    # the written file loads weights-only with torch's defaults plus numpy only: no mmengine class,
    # no getattr
    import zipfile
    with zipfile.ZipFile(path) as z:
        data = z.read(next(n for n in z.namelist() if n.endswith('data.pkl')))
    assert b'getattr' not in data and b'HistoryBuffer' not in data and b'Scheduler' not in data
    loaded = safe_torch_load(path)
    buf = loaded['message_hub']['log_scalars']['train/loss']
    assert isinstance(buf, HistoryBuffer)
    assert (buf.min(), buf.max(), buf.current(), buf.mean()) == (1.0, 3.0, 2.0, 2.0)
    assert loaded['message_hub']['runtime_info']['best_score'] == 0.25
    assert 'anneal_func' not in loaded['param_schedulers'][0]
    assert loaded['param_schedulers'][0]['total_steps'] == 10
    np.testing.assert_array_equal(loaded['rng_states'][0]['numpy'][1],
                                  ckpt['rng_states'][0]['numpy'][1])
    assert torch.equal(loaded['state_dict']['w'], torch.arange(3.0))
    # the live objects were not changed by the save
    assert 'anneal_func' in ckpt['param_schedulers'][0]
    assert isinstance(ckpt['message_hub']['log_scalars']['train/loss'], HistoryBuffer)


def test_legacy_mmengine_checkpoint_still_loads(tmp_path):
    """A file as mmengine wrote it before (torch.save of HistoryBuffers and scheduler functions,
    i.e. with builtins.getattr in the pickle) loads, without getattr being allowed in general and
    without HistoryBuffer.__setstate__ touching its class-level table."""
    path = str(tmp_path / 'old.pth')
    torch.save(mmengine_style_checkpoint(), path)
    with pytest.raises(pickle.UnpicklingError, match='HistoryBuffer'):
        torch.load(path, weights_only=True)  # what a bare weights-only load says
    import zipfile
    with zipfile.ZipFile(path) as z:
        assert b'getattr' in z.read(next(n for n in z.namelist() if n.endswith('data.pkl')))
    table = dict(HistoryBuffer._statistics_methods)
    loaded = safe_torch_load(path)
    assert HistoryBuffer._statistics_methods == table
    buf = loaded['message_hub']['log_scalars']['train/loss']
    assert isinstance(buf, HistoryBuffer) and buf.mean() == 2.0 and buf.statistics('max') == 3.0
    assert 'anneal_func' not in loaded['param_schedulers'][0]


def test_numpy_1_and_2_module_names(tmp_path):
    """A file written under numpy 2 names numpy._core.multiarray, under numpy 1 numpy.core."""
    path = str(tmp_path / 'np.pth')
    torch.save({'a': np.arange(4, dtype=np.int32), 's': np.float32(1.5)}, path)
    import zipfile
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        blobs = {n: z.read(n) for n in names}
    pkl = next(n for n in names if n.endswith('data.pkl'))
    here = b'numpy._core.multiarray' if b'numpy._core.multiarray' in blobs[pkl] else \
        b'numpy.core.multiarray'
    other = b'numpy.core.multiarray' if here == b'numpy._core.multiarray' else \
        b'numpy._core.multiarray'
    # GLOBAL opcodes write "module\nname\n"; swap the module name (lengths differ by 1, which
    # the text opcode does not care about)
    blobs[pkl] = blobs[pkl].replace(here.replace(b'.multiarray', b'.multiarray\n'),
                                    other.replace(b'.multiarray', b'.multiarray\n'))
    assert other in blobs[pkl]
    swapped = str(tmp_path / 'np_other.pth')
    with zipfile.ZipFile(swapped, 'w', zipfile.ZIP_STORED) as z:
        for n in names:
            z.writestr(n, blobs[n])
    for p in (path, swapped):
        out = safe_torch_load(p)
        np.testing.assert_array_equal(out['a'], np.arange(4))
        assert out['s'] == np.float32(1.5)


def test_truncated_and_empty_files_are_named(tmp_path):
    good = str(tmp_path / 'good.pth')
    atomic_torch_save({'state_dict': {'w': torch.ones(1000)}}, good)
    cut = tmp_path / 'cut.pth'
    cut.write_bytes(open(good, 'rb').read()[:-200])
    empty = tmp_path / 'empty.pth'
    empty.write_bytes(b'')
    for path in (cut, empty):
        assert checkpoint_problem(str(path)) is not None
        with pytest.raises(CheckpointReadError, match=str(path)):
            safe_torch_load(str(path))
    assert checkpoint_problem(good) is None


def test_atomic_save_leaves_nothing_half_written(tmp_path, monkeypatch):
    path = str(tmp_path / 'epoch_3.pth')
    atomic_torch_save({'v': 1}, path)
    real_save = torch.save

    def disk_full(obj, f, *a, **k):
        real_save(obj, f, *a, **k)
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(torch, 'save', disk_full)
    with pytest.raises(OSError, match='No space'):
        atomic_torch_save({'v': 2}, path)
    monkeypatch.setattr(torch, 'save', real_save)
    assert safe_torch_load(path) == {'v': 1}  # the old file, intact
    assert os.listdir(tmp_path) == ['epoch_3.pth']  # no temporary left


def test_resume_auto_skips_or_reports_broken_files(tmp_path):
    work = tmp_path / 'work'
    work.mkdir()
    assert find_resumable_checkpoint(str(work)) is None  # nothing yet: a new run
    (work / 'epoch_1.pth').write_bytes(b'PK\x03\x04 cut off')
    with pytest.raises(CheckpointReadError) as err:
        find_resumable_checkpoint(str(work))
    assert 'epoch_1.pth' in str(err.value) and 'none can be read' in str(err.value)

    atomic_torch_save({'v': 1}, str(work / 'epoch_1.pth'))
    (work / 'epoch_2.pth').write_bytes(b'')
    (work / 'last_checkpoint').write_text(str(work / 'epoch_2.pth'))
    said = []
    assert find_resumable_checkpoint(str(work), log=said.append) == str(work / 'epoch_1.pth')
    assert 'epoch_2.pth' in said[0] and 'empty' in said[0]


def test_state_dict_coverage():
    model = torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.Linear(2, 1))
    full = model.state_dict()
    check_state_dict_coverage(model, full, 'a.pth')
    check_state_dict_coverage(model, {f'module.{k}': v for k, v in full.items()}, 'a.pth')
    with pytest.raises(CheckpointMismatchError, match='covers 0 of the model'):
        check_state_dict_coverage(model, {}, 'empty.pth')
    foreign = {'conv1.weight': torch.zeros(64, 3, 7, 7), 'fc.bias': torch.zeros(1000)}
    with pytest.raises(CheckpointMismatchError, match='foreign.pth'):
        check_state_dict_coverage(model, foreign, 'foreign.pth')
    bad = dict(full, **{'0.weight': torch.zeros(5, 3)})
    with pytest.raises(CheckpointMismatchError, match='another shape'):
        check_state_dict_coverage(model, bad, 'shape.pth')
    # a tolerated prefix may be missing or extra, and is logged
    partial = {k: v for k, v in full.items() if not k.startswith('1.')}
    said = []
    check_state_dict_coverage(model, dict(partial, **{'extra.w': torch.zeros(1)}), 'p.pth',
                              tolerated_prefixes=('1.', 'extra.'), log=said.append)
    assert '2 missing' in said[0] and '1 unexpected' in said[0]
    with pytest.raises(CheckpointMismatchError):
        check_state_dict_coverage(model, partial, 'p.pth')


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))
