"""Every loader a user's file reaches refuses a file that would run code, and reads legitimate
files of every pickle protocol (0-5) under numpy 1 and numpy 2 module names."""
import os.path as osp
import pickle
import types

import numpy as np
import pytest
import torch
from mmengine.config import Config

from tests.fixtures.checkpoints import malicious_checkpoint
from tests.fixtures.tools import load_tool
from tgrip.utils.checkpoint import (UnsafeCheckpointError, load_weights_file,
                                    safe_torch_load)
from tgrip.utils.config_loading import UnsafeConfigError, config_from_text
from tgrip.utils.safe_pickle import (UnsafePickleError, load_info_file, safe_pickle_load,
                                     safe_pickle_loads)


class _Touch:
    """Unpickling this calls ``open(path, 'w')``: stands for any code a crafted file runs."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, 'w'))


def crafted_infos(path, marker):
    """An info-file-shaped pickle that creates ``marker`` when loaded with plain pickle."""
    with open(path, 'wb') as f:
        pickle.dump(dict(metainfo=dict(version='v1.0-mini'),
                         data_list=[dict(token='t', payload=_Touch(marker))]), f)
    return str(path)


def legit_infos():
    return dict(metainfo=dict(version='v1.0-mini', categories=['car']),
                data_list=[dict(token='a', scene_token='s', timestamp=np.int64(5),
                                pose=np.eye(4, dtype=np.float32), flags=np.array([True, False]),
                                names=np.array(['car', 'bus']), scale=np.float32(0.5),
                                raw=b'\x00\x01', kinds={'x', 'y'})])


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


class _Numpy2Pickler(pickle._Pickler):
    """Writes numpy's globals under numpy 2's module names (``numpy._core.*``), as a file
    pickled under numpy 2 has them, whatever numpy runs here."""

    def save_global(self, obj, name=None):
        module = getattr(obj, '__module__', '') or ''
        qual = name or getattr(obj, '__qualname__', None) or obj.__name__
        if module.startswith('numpy.core'):
            module = 'numpy._core' + module[len('numpy.core'):]
            if self.proto >= 4:
                self.save(module)
                self.save(qual)
                self.write(pickle.STACK_GLOBAL)
            else:
                self.write(pickle.GLOBAL + f'{module}\n{qual}\n'.encode())
            self.memoize(obj)
            return
        super().save_global(obj, name)

    # the base class's dispatch table holds its own save_global for Python functions
    dispatch = dict(pickle._Pickler.dispatch)
    dispatch[types.FunctionType] = save_global


@pytest.mark.parametrize('protocol', range(pickle.HIGHEST_PROTOCOL + 1))
@pytest.mark.parametrize('numpy_names', ['numpy1', 'numpy2'])
def test_info_files_of_every_protocol_and_numpy_load(tmp_path, protocol, numpy_names):
    infos = legit_infos()
    path = tmp_path / f'infos_p{protocol}.pkl'
    with open(path, 'wb') as f:
        if numpy_names == 'numpy2':
            _Numpy2Pickler(f, protocol=protocol).dump(infos)
        else:
            pickle.dump(infos, f, protocol=protocol)
    raw = path.read_bytes()
    if numpy_names == 'numpy2' and protocol >= 2:
        assert b'numpy._core' in raw and b'numpy.core' not in raw
    assert _equal(load_info_file(str(path)), infos)


def test_protocol_5_arrays_need_frombuffer_and_load(tmp_path):
    path = tmp_path / 'p5.pkl'
    path.write_bytes(pickle.dumps(legit_infos(), protocol=5))
    assert b'_frombuffer' in path.read_bytes()
    assert _equal(safe_pickle_load(str(path)), legit_infos())


def test_crafted_info_file_is_refused_by_every_reader(tmp_path):
    marker = tmp_path / 'ran'
    bad = crafted_infos(tmp_path / 'tgrip_infos_val.pkl', marker)
    readers = {
        'load_info_file': lambda: load_info_file(bad),
        'safe_pickle_loads': lambda: safe_pickle_loads(open(bad, 'rb').read(), bad),
    }
    from tgrip.apis.inference import scene_frame_infos
    cfg = Config(dict(test_dataloader=dict(dataset=dict(data_root=str(tmp_path),
                                                        ann_file='tgrip_infos_val.pkl'))))
    readers['apis.scene_frame_infos (tools/stream.py)'] = lambda: scene_frame_infos(cfg)
    from tgrip.teachers.cache_builder import load_sources
    readers['teachers.load_sources (tools/create_semantic_gt.py)'] = lambda: load_sources(
        [dict(split='val', path=bad, img_root=str(tmp_path))])
    readers['tools/create_data.py summary'] = lambda: load_tool('create_data').summarize(
        dict(val=bad))
    from tgrip.datasets import NuScenesBEVDataset
    readers['NuScenesBEVDataset'] = lambda: NuScenesBEVDataset(
        ann_file=bad, data_root=str(tmp_path), pipeline=[], lazy_init=False,
        bev_grid=dict(xbound=(-20.0, 20.0, 1.0), ybound=(-20.0, 20.0, 1.0),
                      zbound=(-10.0, 10.0, 20.0)))
    for name, read in readers.items():
        with pytest.raises(UnsafePickleError, match=r'builtins\.open|io\.open') as info:
            read()
        assert 'tgrip_infos_val.pkl' in str(info.value), name
        assert not marker.exists(), f'{name} ran the file\'s code'


def test_crafted_checkpoint_is_refused_by_every_reader(tmp_path):
    """Every checkpoint reader refuses the file unrun (the authors' Lightning reader:
    tests/test_official/test_official_reader.py)."""
    marker = tmp_path / 'ran'
    bad = malicious_checkpoint(tmp_path / 'evil.pth', marker)
    from tgrip.apis.inference import load_model_weights
    from tgrip.utils.checkpoint import load_local_checkpoint
    readers = {
        'safe_torch_load': (lambda: safe_torch_load(bad), UnsafeCheckpointError),
        'load_weights_file (backbone / teacher weights)': (lambda: load_weights_file(bad),
                                                           UnsafeCheckpointError),
        'mmengine CheckpointLoader scheme': (lambda: load_local_checkpoint(bad),
                                             UnsafeCheckpointError),
        'apis.load_model_weights': (lambda: load_model_weights(torch.nn.Linear(1, 1), bad),
                                    UnsafeCheckpointError),
    }
    for name, (read, error) in readers.items():
        with pytest.raises(error):
            read()
        assert not marker.exists(), f'{name} ran the file\'s code'


def test_timm_backbone_weights_file_is_loaded_weights_only(tmp_path):
    marker = tmp_path / 'ran'
    bad = malicious_checkpoint(tmp_path / 'backbone.pth', marker)
    from tgrip.models.backbones.timm_backbone import TimmBackbone
    with pytest.raises(UnsafeCheckpointError, match='backbone.pth'):
        TimmBackbone(model_name='efficientvit_b0', pretrained=bad)
    assert not marker.exists()


def test_checkpoint_meta_cfg_is_parsed_not_run(tmp_path):
    """tools/export.py reads the training config stored in a checkpoint: as data, never code."""
    marker = tmp_path / 'ran'
    code = f"model = dict(type='TGRIP')\nx = open({str(marker)!r}, 'w')\n"
    with pytest.raises(UnsafeConfigError, match='not plain data'):
        config_from_text(code, 'ckpt meta.cfg')
    with pytest.raises(UnsafeConfigError, match='assignments'):
        config_from_text(f"import os\nos.system('touch {marker}')\n")
    ckpt = tmp_path / 'train.pth'
    torch.save(dict(meta=dict(cfg=code), state_dict={'w': torch.zeros(1)}), ckpt)
    export = load_tool('export')
    with pytest.raises(UnsafeConfigError, match='train.pth meta.cfg'):
        export.main([str(ckpt), '--out', str(tmp_path / 'out.pth')])
    assert not marker.exists()
    assert not osp.exists(tmp_path / 'out.pth')


def test_stored_pretty_text_round_trips():
    cfg = Config.fromfile(osp.join(osp.dirname(__file__), '..', '..', 'configs', 'demo',
                                   'demo_tgrip.py'))
    assert config_from_text(cfg.pretty_text).to_dict() == cfg.to_dict()
