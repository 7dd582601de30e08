"""tools/stream.py keeps a scene name from the info file inside its output folder."""
import os
import os.path as osp
import pickle
import shutil

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool
from tgrip.utils.path_safety import safe_filename
from tgrip.utils.safe_pickle import load_info_file

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def test_stream_output_names_are_sanitised(tmp_path, demo_dataroot):
    root = tmp_path / 'root'
    shutil.copytree(demo_dataroot, root, symlinks=True)
    infos = load_info_file(str(root / 'tgrip_infos_val.pkl'))
    first = infos['data_list'][0]['scene_token']
    evil = '../../escaped scene'
    for info in infos['data_list']:
        if info['scene_token'] == first:
            info['scene_name'] = evil
    with open(root / 'tgrip_infos_val.pkl', 'wb') as f:
        pickle.dump(infos, f)
    work = tmp_path / 'work' / 'inner'
    os.makedirs(work)
    load_tool('stream').main([
        DEMO_CFG, 'none', '--scene', evil, '--max-frames', '1', '--no-gif', '--cfg-options',
        f'test_dataloader.dataset.data_root={root}/', f'work_dir={work}'])
    out = work / 'stream' / safe_filename(evil)
    assert '/' not in safe_filename(evil) and not safe_filename(evil).startswith('.')
    assert (out / 'latency.json').is_file()
    assert not list(tmp_path.glob('escaped*')) and not list((tmp_path / 'work').glob('esc*'))
