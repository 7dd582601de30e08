"""NuScenesBEVDataset: windows inside scenes, skipped short scenes, indices, pipeline output."""
import os.path as osp

import mmengine
import numpy as np
import pytest

from tgrip.datasets.nuscenes_bev_dataset import NuScenesBEVDataset

LONG = dict(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5), zbound=(-10.0, 10.0, 20.0))


def fake_sample(scene, idx):
    return dict(token=f'{scene}-{idx}', scene_token=scene, scene_name=f'scene-{scene}',
                frame_idx=idx, timestamp=idx * 500000, ego2global=np.eye(4),
                cams=dict(CAM_FRONT=dict(img_path=f'samples/CAM_FRONT/{scene}_{idx}.jpg')),
                anns=[])


@pytest.fixture
def infos_file(tmp_path):
    # scene a: 9 samples (3 windows of 7), scene b: 5 samples (too short), scene c: 7 (1 window)
    data = [fake_sample(s, i) for s, n in (('a', 9), ('b', 5), ('c', 7)) for i in range(n)]
    path = tmp_path / 'infos.pkl'
    mmengine.dump(dict(metainfo=dict(version='v1.0-mini', split='train'), data_list=data),
                  str(path))
    return str(path)


def test_windows_stay_inside_scenes(infos_file, tmp_path):
    ds = NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG)
    assert len(ds) == 4
    assert ds.num_skipped_scenes == 1
    item = ds.get_data_info(0)
    assert item['token'] == 'a-2'
    assert [i['token'] for i in item['input_infos']] == ['a-0', 'a-1', 'a-2']
    assert [i['token'] for i in item['output_infos']] == ['a-1', 'a-2', 'a-3', 'a-4', 'a-5',
                                                           'a-6']
    for idx in range(len(ds)):
        item = ds.get_data_info(idx)
        scenes = {i['scene_token'] for i in item['input_infos'] + item['output_infos']}
        assert scenes == {item['scene_token']}
    assert ds.get_data_info(3)['token'] == 'c-2'
    # absolute image paths under the data root; the grid travels with every item
    path = ds.get_data_info(0)['input_infos'][0]['cams']['CAM_FRONT']['img_path']
    assert path == osp.join(str(tmp_path), 'samples/CAM_FRONT/a_0.jpg')
    assert ds.metainfo['bev_grid'] == LONG and ds.get_data_info(0)['bev_grid'] == LONG


def test_short_scene_logged_and_indices(infos_file, tmp_path, capsys):
    ds = NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG,
                            indices=2)
    assert len(ds) == 2
    assert [ds.get_data_info(i)['token'] for i in range(2)] == ['a-2', 'a-3']
    # a custom window: 2 inputs and 3 outputs
    ds = NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG,
                            input_frames=(-1, 0), output_frames=(0, 1, 2))
    assert len(ds) == (9 - 3) + (5 - 3) + (7 - 3)
    assert ds.num_skipped_scenes == 0


def test_bad_input(tmp_path):
    with pytest.raises(FileNotFoundError, match='create_data'):
        NuScenesBEVDataset(ann_file=str(tmp_path / 'missing.pkl'), bev_grid=LONG)
    with pytest.raises(ValueError, match='present frame'):
        NuScenesBEVDataset(ann_file='x.pkl', bev_grid=LONG, input_frames=(-2, -1))


def test_scenes_keeps_the_named_scenes_only(infos_file, tmp_path):
    ds = NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG,
                            scenes=['scene-c'])
    assert [ds.get_data_info(i)['token'] for i in range(len(ds))] == ['c-2']
    both = NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG,
                              scenes=('scene-c', 'scene-a'))
    assert [both.get_data_info(i)['token'] for i in range(len(both))] == \
        ['a-2', 'a-3', 'a-4', 'c-2']
    assert NuScenesBEVDataset(ann_file=infos_file, data_root=str(tmp_path), bev_grid=LONG,
                              scenes='scene-a').scenes == ('scene-a', )
    with pytest.raises(ValueError, match=r"\['scene-x'\] are not in the file; its scenes are "
                                         r"\['scene-a', 'scene-b', 'scene-c'\]"):
        NuScenesBEVDataset(ann_file=infos_file, bev_grid=LONG, scenes=('scene-a', 'scene-x'))
    with pytest.raises(ValueError, match='non-empty list of scene names'):
        NuScenesBEVDataset(ann_file=infos_file, bev_grid=LONG, scenes=[])
