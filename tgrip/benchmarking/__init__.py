"""The measurements behind ``tools/benchmark.py``, one module per kind: the data pipeline, the
semantic teacher, the network, the network per runtime backend (exported graphs), the
post-processing + metric, and training beside a busy process (thread settings). Each
``bench_*`` returns rows (dicts) that :func:`format_table` prints; :func:`machine` names where
they were taken. The package is the top floor of ``tgrip``: it uses the apis, the evaluation,
the models and the teachers, and nothing in ``tgrip`` imports it (``tools/benchmark.py`` and
``tools/device_check.py`` do)."""
from .backends import BENCH_BACKENDS, bench_backends
from .contention import THREAD_SETTINGS, bench_contention
from .data import bench_data
from .metric import bench_metric
from .model import (bench_gather_backward, bench_history_no_grad, bench_model,
                    bench_train_step)
from .report import format_table, machine
from .step_breakdown import bench_step_breakdown
from .teacher import NUSCENES_TRAINVAL, bench_teacher, store_bytes

__all__ = ['bench_data', 'bench_teacher', 'bench_model', 'bench_train_step',
           'bench_gather_backward', 'bench_history_no_grad', 'bench_step_breakdown',
           'bench_metric', 'bench_contention',
           'THREAD_SETTINGS', 'format_table', 'machine', 'store_bytes', 'NUSCENES_TRAINVAL',
           'bench_backends', 'BENCH_BACKENDS']
