"""tgrip.benchmarking.inputs: without infos the network is timed on synthetic inputs of the
config's shapes, seen by a ring of six outward-looking cameras."""
import os.path as osp

import numpy as np
import torch

from conftest import REPO_ROOT

DEMO_TGRIP = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_tgrip.py')


def test_synthetic_inputs_have_the_config_shapes_and_a_camera_ring(tmp_path):
    from mmengine.registry import init_default_scope

    from tgrip.benchmarking.inputs import _model_inputs
    from tgrip.utils import load_config, register_all_modules
    register_all_modules(init_default_scope=False)
    cfg = load_config(DEMO_TGRIP, {'test_dataloader.dataset.data_root': f'{tmp_path}/'})
    init_default_scope('tgrip')
    model, batch, source = _model_inputs(cfg, 2, torch.device('cpu'))
    inputs = batch['inputs']  # pseudo_collate: key -> one entry per item
    assert source == 'synthetic' and len(inputs['imgs']) == len(batch['data_samples']) == 2
    t_in, (h, w) = len(cfg.input_frames), cfg.image_size
    imgs = inputs['imgs'][0]
    assert imgs.shape == (t_in, 6, 3, h, w) and imgs.dtype == torch.uint8
    cam2ego = inputs['cam2ego'][0][0].double().numpy()  # (6, 4, 4), the same for every frame
    rot = cam2ego[:, :3, :3]
    assert np.allclose(rot @ rot.transpose(0, 2, 1), np.eye(3), atol=1e-6)
    assert np.allclose(np.linalg.det(rot), 1.0, atol=1e-6)
    # the optical axes (camera z in ego) point outwards, 60 degrees apart, level
    axes = rot[:, :, 2]
    yaws = np.degrees(np.arctan2(axes[:, 1], axes[:, 0])) % 360
    assert np.allclose(yaws, np.arange(6) * 60.0, atol=1e-4) and np.allclose(axes[:, 2], 0)
    # the batch runs through the model's own preprocessor
    data = model.data_preprocessor(batch, False)
    assert data['inputs']['imgs'].shape == (2, t_in, 6, 3, h, w)
