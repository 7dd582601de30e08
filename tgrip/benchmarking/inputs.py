"""The network of a config and a batch to time it on: the test split's first window when its
infos exist, else synthetic images of the config's size seen by a ring of six cameras."""

__all__ = ['_model_inputs']


def _model_inputs(cfg, batch_size: int, device):
    """The config's model (built, not moved to ``device``) and a collated batch of
    ``batch_size`` copies of one window (imgs (T_in, N, 3, H, W) uint8, cam2img (T_in, N, 3, 3),
    cam2ego (T_in, N, 4, 4), ...), ready for the model's data preprocessor.

    Returns:
        tuple: ``(model, batch, source)``, source ``'test window 0'`` or ``'synthetic'``.
    """
    import numpy as np
    import torch
    from mmengine.dataset import pseudo_collate

    from tgrip.registry import DATASETS, MODELS
    source = 'synthetic'
    batch = None
    try:
        dataset = DATASETS.build(cfg.test_dataloader.dataset)
        item = dataset[0]
        batch = pseudo_collate([item] * batch_size)
        source = 'test window 0'
    except Exception:  # no infos / images: synthetic inputs of the configured shapes
        pass
    if batch is None:
        from tgrip.structures import BEVDataSample
        t_in = len(cfg.get('input_frames', (-2, -1, 0)))
        h, w = cfg.get('image_size', (448, 800))
        n = 6
        cam2img = np.array([[0.6 * w, 0, w / 2], [0, 0.6 * w, h / 2], [0, 0, 1]], np.float32)
        cam2ego = np.zeros((n, 4, 4), np.float32)
        for k in range(n):  # a ring of cameras looking outwards (x forward, z up)
            yaw = 2 * np.pi * k / n
            fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
            rot = np.stack([-left, np.array([0, 0, -1.0]), fwd], axis=1)  # cam axes in ego
            cam2ego[k, :3, :3], cam2ego[k, :3, 3], cam2ego[k, 3, 3] = rot, (1.0, 0, 1.6), 1
        gen = torch.Generator().manual_seed(0)
        inputs = dict(
            imgs=torch.randint(0, 256, (t_in, n, 3, h, w), generator=gen, dtype=torch.uint8),
            cam2img=torch.from_numpy(np.broadcast_to(cam2img, (t_in, n, 3, 3)).copy()),
            cam2ego=torch.from_numpy(np.broadcast_to(cam2ego, (t_in, n, 4, 4)).copy()),
            ego2present=torch.eye(4).repeat(t_in, 1, 1), ego_prev2cur=torch.eye(4).repeat(
                t_in, 1, 1), bev_aug=torch.eye(4))
        batch = pseudo_collate([dict(inputs=inputs, data_samples=BEVDataSample())] *
                               batch_size)
    model = MODELS.build(cfg.model)
    return model, batch, source
