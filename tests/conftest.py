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


@pytest.fixture(scope='session')
def demo_export(demo_dataroot, tmp_path_factory):
    """The demo model exported once for tests/test_deployment: the full split through
    ``export_from_config``, the streaming split through tools/deployment/export_onnx.py (the
    tool's own path), both from one saved checkpoint.

    Returns dict: cfg, model (seeded demo baseline), ckpt (its weights with the guard identity),
    options (--cfg-options for the demo data), inputs (a window), ref (eager outputs) and
    dirs (split -> folder of exported graphs)."""
    pytest.importorskip('onnx', reason='the deploy extra (pip install -e .[deploy]) is not '
                        'installed')
    from mmengine.config import Config

    from tests.fixtures.tools import load_tool
    from tgrip.apis import export_from_config, init_model
    from tgrip.apis.onnx_export import example_inputs
    from tgrip.engine.hooks.checkpoint_guard_hook import checkpoint_identity
    from tgrip.utils import resolve_config_refs
    loaders = ('train_dataloader', 'val_dataloader', 'test_dataloader')
    options = [f'{loader}.dataset.data_root={demo_dataroot}/' for loader in loaders]
    config = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
    cfg = resolve_config_refs(Config.fromfile(config))
    for loader in loaders:
        cfg[loader].dataset.data_root = demo_dataroot + '/'
    torch.manual_seed(0)
    model = init_model(cfg, None, 'cpu')
    root = tmp_path_factory.mktemp('onnx')
    ckpt = str(root / 'demo.pth')
    torch.save(dict(meta=dict(tgrip=checkpoint_identity(model, cfg)),
                    state_dict=model.state_dict()), ckpt)
    inputs = example_inputs(model, (112, 200))
    with torch.no_grad():
        ref = model._forward(inputs)
    dirs = dict(full=str(root / 'full'), streaming=str(root / 'streaming'))
    export_from_config(cfg, model, dirs['full'], split='full')
    rc = load_tool('deployment/export_onnx').main([
        config, ckpt, '--out', dirs['streaming'], '--split', 'streaming', '--cfg-options',
        *options])
    assert rc == 0
    return dict(cfg=cfg, model=model, ckpt=ckpt, options=options, inputs=inputs, ref=ref,
                dirs=dirs)
