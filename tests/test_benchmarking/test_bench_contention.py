"""tgrip.benchmarking.bench_contention: each thread setting measured in its own process, idle
and beside a busy one."""
import os.path as osp

from conftest import REPO_ROOT


def test_contention_rows_measure_each_setting_in_its_own_process():
    """One round, one step: the measured process runs with the setting's environment (1 thread
    here, idle and beside the spinning process) and the row reports both times."""
    import pytest

    from tgrip.benchmarking import bench_contention, format_table
    config = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_train.py')
    (row, ) = bench_contention(config, steps=1, warmup=0, rounds=1,
                               settings=['1-thread'])
    assert row['threads_idle'] == row['threads_busy'] == 1
    assert row['idle_s'] > 0 and row['busy_s'] > 0
    assert row['busy_over_idle'] == pytest.approx(row['busy_s'] / row['idle_s'])
    assert '| contention | tgrip_tiny_train.py |' in format_table([row])
    assert row['setting'].startswith('1 thread') and row['malloc_tuned'] is False
    with pytest.raises(ValueError, match='unknown thread settings'):
        bench_contention(config, settings=['8 threads'])
