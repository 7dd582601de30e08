"""Shared test set-up: offline, CPU only, one intra-op thread, the repository root importable.

One thread per process: the suite runs on shared 2-core machines, and torch / OpenMP default to
one thread per core in every process (the tools' subprocesses, DataLoader workers, the 2-rank DDP
test): oversubscribed, an iteration of the tiny model went from ~0.3 s to ~20 s. The variables are
inherited by the subprocesses. A test that needs more threads sets them itself (and restores
them); run with e.g. ``OMP_NUM_THREADS=2 pytest`` to override for a whole session.
"""
import os
import os.path as osp
import sys

for _var in ('OMP_NUM_THREADS', 'MKL_NUM_THREADS', 'OPENBLAS_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
os.environ['HF_HUB_OFFLINE'] = '1'
os.environ['TRANSFORMERS_OFFLINE'] = '1'
os.environ.setdefault('MPLBACKEND', 'Agg')
os.environ['CUDA_VISIBLE_DEVICES'] = ''  # the suite is CPU-only by design

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

import pytest  # noqa: E402
import torch  # noqa: E402

# torch may have been imported (by a plugin) before the variables above were set
torch.set_num_threads(int(os.environ['OMP_NUM_THREADS']))


@pytest.fixture(scope='session')
def demo_dataroot(tmp_path_factory):
    """A small generated nuScenes-format dataroot with its TGRIP info files (built once)."""
    from tgrip.datasets.converters import create_nuscenes_infos
    from tgrip.datasets.synthetic import generate_demo_dataroot
    root = tmp_path_factory.mktemp('demo') / 'nuscenes'
    generate_demo_dataroot(str(root), scenes=2, samples=8, seed=0, image_scale=0.25)
    create_nuscenes_infos(str(root), 'v1.0-mini', progress=False)
    return str(root)
