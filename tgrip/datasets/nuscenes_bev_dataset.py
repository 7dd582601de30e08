"""Temporal windows over the TGRIP nuScenes info files.

An item is a window of consecutive key frames of one scene: ``input_frames`` (default t = −2, −1,
0) feed the network and ``output_frames`` (default t = −1 … 4) are predicted; t = 0 is the
"present" sample. Windows slide with stride 1 and never cross a scene; scenes shorter than the
window are skipped (and counted once in the log). The transforms build images and targets from
the per-frame infos that an item carries.
"""
import copy
import os.path as osp
import pickle
from typing import List, Optional, Sequence

import numpy as np
from mmengine.dataset import BaseDataset
from mmengine.logging import print_log

from tgrip.datasets.nuscenes_constants import CAM_ORDER, VEHICLE_CATEGORIES
from tgrip.registry import DATASETS


@DATASETS.register_module()
class NuScenesBEVDataset(BaseDataset):
    """Sliding temporal windows of nuScenes samples for BEV instance prediction.

    Args:
        ann_file: info file written by ``tools/create_data.py`` (``tgrip_infos_{split}.pkl``).
        bev_grid: ``dict(xbound, ybound, zbound)``; stored in the metainfo and in every item so
            targets, model and metric read the same grid.
        input_frames: frame offsets (relative to the present) of the network inputs.
        output_frames: frame offsets of the predicted / supervised frames.
        data_prefix: ``dict(img='')``: folder of the images relative to ``data_root``.
        **kwargs: the rest of mmengine's ``BaseDataset`` (``pipeline``, ``indices``,
            ``test_mode``, ``serialize_data`` ...).

    An item (before the pipeline) holds ``token`` / ``scene_token`` / ``scene_name`` of the
    present sample, ``input_infos`` (len(input_frames) sample infos, oldest first) and
    ``output_infos`` (len(output_frames)), with absolute image paths, ``present_ego2global``
    (4, 4), ``bev_grid``, ``cam_order`` and ``frame_offsets``.
    """

    METAINFO = dict(categories=VEHICLE_CATEGORIES, cam_order=CAM_ORDER)

    def __init__(self,
                 ann_file: str,
                 bev_grid: dict,
                 input_frames: Sequence[int] = (-2, -1, 0),
                 output_frames: Sequence[int] = (-1, 0, 1, 2, 3, 4),
                 data_prefix: Optional[dict] = None,
                 **kwargs):
        self.bev_grid = dict(bev_grid)
        self.input_frames = tuple(int(t) for t in input_frames)
        self.output_frames = tuple(int(t) for t in output_frames)
        if 0 not in self.input_frames:
            raise ValueError(f'input_frames must contain the present frame 0, '
                             f'got {self.input_frames}')
        if list(self.input_frames) != sorted(self.input_frames) or \
                list(self.output_frames) != sorted(self.output_frames):
            raise ValueError('input_frames and output_frames must be increasing')
        self._samples: List[bytes] = []
        super().__init__(ann_file=ann_file, data_prefix=data_prefix or dict(img=''), **kwargs)
        self._metainfo.update(bev_grid=self.bev_grid, input_frames=self.input_frames,
                              output_frames=self.output_frames)

    # -- loading ---------------------------------------------------------------------------
    def load_data_list(self) -> List[dict]:
        """Read the info file and list the windows (small dicts of sample indices)."""
        if not osp.isfile(self.ann_file):
            raise FileNotFoundError(
                f'info file "{self.ann_file}" does not exist; create it with '
                f'`python tools/create_data.py --data-root {self.data_root or "<root>"}`')
        import mmengine
        infos = mmengine.load(self.ann_file)
        if not isinstance(infos, dict) or 'data_list' not in infos:
            raise ValueError(f'"{self.ann_file}" is not a TGRIP info file (no data_list)')
        self._metainfo.update({k: v for k, v in infos.get('metainfo', {}).items()
                               if k not in ('categories', 'cam_order')})
        samples = infos['data_list']

        lo = min(self.input_frames + self.output_frames)
        hi = max(self.input_frames + self.output_frames)
        windows, skipped, scene_start = [], [], 0
        # Samples are stored scene by scene in time order; split them into scene runs.
        for end in range(1, len(samples) + 1):
            if end < len(samples) and samples[end]['scene_token'] == \
                    samples[scene_start]['scene_token']:
                continue
            run = range(scene_start, end)
            if len(run) < hi - lo + 1:
                skipped.append(samples[scene_start]['scene_name'])
            for present in range(scene_start - lo, end - hi):
                windows.append(dict(
                    present=present,
                    token=samples[present]['token'],
                    scene_token=samples[present]['scene_token'],
                    scene_name=samples[present]['scene_name'],
                    input_idx=[present + t for t in self.input_frames],
                    output_idx=[present + t for t in self.output_frames]))
            scene_start = end
        if skipped:
            print_log(f'{len(skipped)} scene(s) shorter than the {hi - lo + 1}-frame window '
                      f'skipped: {", ".join(skipped)}', logger='current')
        self.num_skipped_scenes = len(skipped)
        # Per-sample infos are pickled once, so workers share them without copy-on-read growth.
        self._samples = [pickle.dumps(s, protocol=pickle.HIGHEST_PROTOCOL) for s in samples]
        return windows

    def _sample(self, idx: int) -> dict:
        info = pickle.loads(self._samples[idx])
        img_root = self.data_prefix.get('img', '') or self.data_root or ''
        for cam in info['cams'].values():
            cam['img_path'] = osp.join(img_root, cam['img_path'])
        return info

    def get_data_info(self, idx: int) -> dict:
        window = super().get_data_info(idx)
        item = dict(
            sample_idx=idx,
            token=window['token'],
            scene_token=window['scene_token'],
            scene_name=window['scene_name'],
            input_infos=[self._sample(i) for i in window['input_idx']],
            output_infos=[self._sample(i) for i in window['output_idx']],
            bev_grid=copy.deepcopy(self.bev_grid),
            cam_order=list(self.metainfo['cam_order']),
            input_frames=self.input_frames,
            output_frames=self.output_frames,
        )
        present = item['input_infos'][self.input_frames.index(0)]
        item['present_ego2global'] = np.asarray(present['ego2global'], dtype=np.float64)
        return item
