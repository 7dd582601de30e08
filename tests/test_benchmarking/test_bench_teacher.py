"""tools/benchmark.py --teacher: crops/s and bytes per embedding on the demo data."""
from tests.fixtures.teacher_fixtures import DEMO_TEACHER_CFG, load_tool
from tgrip.benchmarking import store_bytes


def test_benchmark_teacher_section(demo_dataroot, tmp_path, capsys):
    bench = load_tool('benchmark')
    root = demo_dataroot.rstrip('/') + '/'
    rows = bench.main(['--teacher', DEMO_TEACHER_CFG, '--workers', '0', '--crops', '40',
                       '--repeats', '1', '--batch-size', '16', '--json', str(tmp_path / 'b.json'),
                       '--cfg-options', f'train_dataloader.dataset.data_root={root}',
                       f'semantic_cache.root={tmp_path}/cache'])
    modes = {r['mode']: r for r in rows}
    assert set(modes) == {'model', 'end-to-end', 'storage'}
    assert modes['model']['crops_per_s'] > 0 and modes['end-to-end']['crops_per_s'] > 0
    storage = modes['storage']
    assert storage['matrix_bytes_per_embedding'] == 64  # 32-d float16
    assert storage['bytes_per_embedding'] > 64 and storage['embeddings'] >= 40
    # 768-d fp16 for all nuScenes vehicles: the figure the paper quotes (~1 GB)
    assert 0.5e9 < store_bytes(662856, 34149, 768) < 1.2e9
    out = capsys.readouterr().out
    assert 'crops/s' in out and 'B/embedding' in out and 'GB' in out
