"""tools/stream.py: a whole demo scene frame by frame -> pictures, GIF and per-frame latency."""
import json
import os.path as osp

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool

DEMO_CFG = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')


def test_stream_tool_writes_pictures_and_latency(tmp_path, demo_dataroot):
    import mmengine
    scene = mmengine.load(osp.join(demo_dataroot, 'tgrip_infos_val.pkl'))['data_list'][0][
        'scene_name']
    out = tmp_path / 'stream'
    summary = load_tool('stream').main([
        DEMO_CFG, 'none', '--scene', scene, '--out-dir', str(out), '--warmup', 'wait',
        '--cfg-options', f'test_dataloader.dataset.data_root={demo_dataroot}/'])
    records = json.loads((out / 'latency.json').read_text())['records']
    assert len(records) == summary['frames'] >= 5
    assert [r['state'] for r in records[:3]] == ['waiting', 'waiting', 'full']
    assert all(r['state'] == 'full' and r['timings_ms']['total'] > 0 for r in records[2:])
    assert summary['median_full_window_ms'] > 0
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert len(pngs) == len(records) - 2 and pngs[0].startswith('002_')
    assert (out / f'{scene}.gif').is_file()
