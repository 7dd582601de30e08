"""NuScenesBEVDataset refuses bad infos when it reads them, naming the file and the sample."""
import os.path as osp
import pickle

import numpy as np
import pytest

from tgrip.registry import DATASETS
from tgrip.utils import register_all_modules

GRID = dict(xbound=(-20.0, 20.0, 1.0), ybound=(-20.0, 20.0, 1.0), zbound=(-10.0, 10.0, 20.0))


def infos_of(root, split='train'):
    with open(osp.join(root, f'tgrip_infos_{split}.pkl'), 'rb') as f:
        return pickle.load(f)


def write(infos, path):
    with open(path, 'wb') as f:
        pickle.dump(infos, f)
    return str(path)


def build(root, ann_file, pipeline=(), **kwargs):
    register_all_modules(init_default_scope=True)
    return DATASETS.build(dict(type='NuScenesBEVDataset', data_root=root, ann_file=ann_file,
                               bev_grid=GRID, pipeline=list(pipeline), **kwargs))


@pytest.mark.parametrize('where,key,value,expect', [
    ('cam', 'cam2img', np.zeros((3, 3)), 'singular'),
    ('cam', 'cam2img', np.diag([500.0, 500.0, 0.0]), 'singular'),
    ('cam', 'cam2ego', np.zeros((4, 4)), 'not a rigid transform'),
    ('cam', 'cam2ego', np.full((4, 4), np.nan), 'not finite'),
    ('sample', 'ego2global', np.zeros((4, 4)), 'not a rigid transform'),
    ('sample', 'ego2global', np.diag([2.0, 2.0, 2.0, 1.0]), 'not a rigid transform'),
])
def test_bad_calibration_is_refused_at_load(tmp_path, demo_dataroot, where, key, value, expect):
    infos = infos_of(demo_dataroot)
    sample = infos['data_list'][3]
    if where == 'cam':
        sample['cams']['CAM_BACK'][key] = value
    else:
        sample[key] = value
    path = write(infos, tmp_path / 'bad_infos.pkl')
    with pytest.raises(ValueError) as err:
        build(demo_dataroot, path)
    msg = str(err.value)
    assert path in msg and sample['token'] in msg and key in msg and expect in msg
    if where == 'cam':
        assert 'CAM_BACK' in msg


def test_good_infos_load(demo_dataroot):
    dataset = build(demo_dataroot, osp.join(demo_dataroot, 'tgrip_infos_train.pkl'))
    assert len(dataset) > 0


def test_truncated_infos_name_the_file(tmp_path, demo_dataroot):
    src = osp.join(demo_dataroot, 'tgrip_infos_train.pkl')
    cut = tmp_path / 'cut.pkl'
    cut.write_bytes(open(src, 'rb').read()[:1000])
    with pytest.raises(ValueError, match=f'{cut}.*cannot be read.*truncated'):
        build(demo_dataroot, str(cut))


def test_infos_pickle_cannot_run_code(tmp_path, demo_dataroot):
    marker = tmp_path / 'code_ran'

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), 'w'))

    infos = infos_of(demo_dataroot)
    infos['metainfo']['x'] = Payload()
    path = write(infos, tmp_path / 'evil.pkl')
    with pytest.raises(pickle.UnpicklingError, match='evil.pkl.*io.open'):
        build(demo_dataroot, path)
    assert not marker.exists()


def test_no_window_left_says_why(tmp_path, demo_dataroot):
    infos = infos_of(demo_dataroot)
    path = write(infos, tmp_path / 'short.pkl')
    # 8 samples per scene; a 10-frame window cannot fit
    with pytest.raises(ValueError) as err:
        build(demo_dataroot, path, input_frames=(-5, -4, -3, -2, -1, 0),
              output_frames=(0, 1, 2, 3, 4))
    msg = str(err.value)
    assert 'short.pkl' in msg and 'no window' in msg and '10 consecutive' in msg
    assert 'longest has 8 samples' in msg
    infos['data_list'] = []
    with pytest.raises(ValueError, match='lists no samples'):
        build(demo_dataroot, write(infos, tmp_path / 'empty.pkl'))
