"""Pack a window into the network inputs and a :class:`BEVDataSample`."""
from typing import Sequence

import numpy as np
import torch
from mmcv.transforms import BaseTransform

from tgrip.geometry import ego_to_present, future_egomotion
from tgrip.registry import TRANSFORMS
from tgrip.structures import BEVDataSample

DEFAULT_TARGET_KEYS = ('gt_segmentation', 'gt_instance', 'gt_centerness', 'gt_offset',
                       'gt_flow', 'gt_semantic_index', 'gt_semantic_table', 'gt_semantic_ignore')
DEFAULT_META_KEYS = ('sample_idx', 'token', 'scene_token', 'scene_name', 'bev_grid',
                     'input_frames', 'output_frames', 'cam_order', 'img_shape', 'ori_shape',
                     'gt_instance_tokens', 'gt_instance_categories')


@TRANSFORMS.register_module()
class PackBEVInputs(BaseTransform):
    """Collect the network inputs and a data sample with the targets and meta.

    Required Keys:
        imgs (T_in, N, H, W, 3) uint8, cam2img (T_in, N, 3, 3), cam2ego (T_in, N, 4, 4),
        input_infos (their ``ego2global``), present_ego2global (4, 4),
        bev_aug (4, 4, optional; identity when absent), target and meta keys when present.

    Added Keys:
        inputs: dict of tensors --
            imgs (T_in, N, 3, H, W) uint8;
            cam2img (T_in, N, 3, 3), cam2ego (T_in, N, 4, 4) float32;
            ego2present (T_in, 4, 4): ego(t) → ego(present), full 6-DoF;
            ego_prev2cur (T_in, 4, 4): ego(t−1) → ego(t), identity for the oldest frame;
            bev_aug (4, 4): the BEV rigid augmentation (identity at test time).
        data_samples: :class:`BEVDataSample` with the targets as tensors and the meta.
    """

    def __init__(self, target_keys: Sequence[str] = DEFAULT_TARGET_KEYS,
                 meta_keys: Sequence[str] = DEFAULT_META_KEYS):
        self.target_keys = tuple(target_keys)
        self.meta_keys = tuple(meta_keys)

    def transform(self, results: dict) -> dict:
        imgs = np.ascontiguousarray(results['imgs'])
        if imgs.ndim != 5 or imgs.shape[-1] != 3:
            raise ValueError(f'imgs must be (T_in, N, H, W, 3), got {imgs.shape} for sample '
                             f'{results.get("token")}')
        ego2global = np.stack([np.asarray(info['ego2global'], dtype=np.float64)
                               for info in results['input_infos']])
        ego2present = ego_to_present(ego2global, results['present_ego2global'])
        # the motion into frame t is the forward motion out of frame t-1
        ego_prev2cur = np.repeat(np.eye(4)[None], len(ego2global), axis=0)
        ego_prev2cur[1:] = future_egomotion(ego2global)[:-1]
        bev_aug = np.asarray(results.get('bev_aug', np.eye(4)), dtype=np.float64)

        inputs = dict(
            imgs=torch.from_numpy(imgs).permute(0, 1, 4, 2, 3).contiguous(),
            cam2img=torch.as_tensor(np.asarray(results['cam2img']), dtype=torch.float32),
            cam2ego=torch.as_tensor(np.asarray(results['cam2ego']), dtype=torch.float32),
            ego2present=torch.as_tensor(ego2present, dtype=torch.float32),
            ego_prev2cur=torch.as_tensor(ego_prev2cur, dtype=torch.float32),
            bev_aug=torch.as_tensor(bev_aug, dtype=torch.float32),
        )
        sample = BEVDataSample(metainfo={k: results[k] for k in self.meta_keys if k in results})
        for key in self.target_keys:
            if key in results:
                value = results[key]
                sample.set_field(torch.from_numpy(np.ascontiguousarray(value))
                                 if isinstance(value, np.ndarray) else value, key)
        return dict(inputs=inputs, data_samples=sample)
