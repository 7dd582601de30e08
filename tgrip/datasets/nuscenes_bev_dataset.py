"""Temporal windows over the TGRIP nuScenes info files.

An item is a window of consecutive key frames of one scene: ``input_frames`` (default t = −2, −1,
0) feed the network and ``output_frames`` (default t = −1 … 4) are predicted; t = 0 is the
"present" sample. Windows slide with stride 1 and never cross a scene; scenes shorter than the
window are skipped (and counted once in the log). The transforms build images and targets from
the per-frame infos that an item carries.

Checked when the infos are read (a clear error naming the file and sample instead of a bare
``linalg`` error deep in the encoder, or training on nonsense): every ego pose, ``cam2ego`` and
``lidar2ego`` must be a finite rigid transform, every ``cam2img`` a finite intrinsic matrix with
positive focal lengths; at least one window must fit; and a pipeline step with a
``check_coverage(sample_tokens, source)`` method (the semantic-GT transform) is shown the
present samples, so a cache built for other infos is refused before training.
"""
import copy
import os.path as osp
import pickle
from typing import List, Optional, Sequence

import numpy as np
from mmengine.dataset import BaseDataset
from mmengine.logging import print_log

from tgrip.structures.nuscenes_constants import CAM_ORDER, VEHICLE_CATEGORIES
from tgrip.registry import DATASETS
from tgrip.utils.safe_pickle import load_info_file, safe_pickle_loads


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
        scenes: names of the scenes to keep (e.g. ``('scene-0103',)``: a validation and a test
            scene from one info file); None keeps every scene. A name the file lacks is an
            error that lists the file's scenes.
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
                 scenes: Optional[Sequence[str]] = None,
                 **kwargs):
        if bev_grid is None:
            raise ValueError(f'{type(self).__name__} ({ann_file}): bev_grid is not set. A config '
                             'takes it from its range (configs/_base_/ranges/) when read with '
                             'tgrip.utils.load_config / resolve_config_refs.')
        self.bev_grid = dict(bev_grid)
        self.input_frames = tuple(int(t) for t in input_frames)
        self.output_frames = tuple(int(t) for t in output_frames)
        if 0 not in self.input_frames:
            raise ValueError(f'input_frames must contain the present frame 0, '
                             f'got {self.input_frames}')
        if list(self.input_frames) != sorted(self.input_frames) or \
                list(self.output_frames) != sorted(self.output_frames):
            raise ValueError('input_frames and output_frames must be increasing')
        if isinstance(scenes, str):
            scenes = (scenes, )
        if scenes is not None and (not scenes or not all(isinstance(n, str) for n in scenes)):
            raise ValueError(f'{type(self).__name__} ({ann_file}): scenes must be None or a '
                             f'non-empty list of scene names, got {scenes!r}')
        self.scenes = None if scenes is None else tuple(scenes)
        self._samples: List[bytes] = []
        super().__init__(ann_file=ann_file, data_prefix=data_prefix or dict(img=''), **kwargs)
        self._metainfo.update(bev_grid=self.bev_grid, input_frames=self.input_frames,
                              output_frames=self.output_frames)

    # -- loading ---------------------------------------------------------------------------
    def load_data_list(self) -> List[dict]:
        """Read the info file and list the windows (small dicts of sample indices)."""
        infos = load_info_file(self.ann_file)  # numpy globals only: cannot run code
        self._metainfo.update({k: v for k, v in infos.get('metainfo', {}).items()
                               if k not in ('categories', 'cam_order')})
        samples = infos['data_list']
        check_calibration(samples, self.ann_file)
        if self.scenes is not None:
            samples = self._keep_scenes(samples)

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
        if not windows:
            longest = max(len(r) for r in _scene_runs(samples))
            raise ValueError(
                f'"{self.ann_file}": no window left. A window needs {hi - lo + 1} consecutive '
                f'samples of one scene (input_frames {self.input_frames}, output_frames '
                f'{self.output_frames}), and all {len(skipped)} scene(s) are shorter (the longest '
                f'has {longest} samples)')
        if skipped:
            print_log(f'{len(skipped)} scene(s) shorter than the {hi - lo + 1}-frame window '
                      f'skipped: {", ".join(skipped)}', logger='current')
        self.num_skipped_scenes = len(skipped)
        self._check_pipeline_coverage(samples, windows)
        # Per-sample infos are pickled once, so workers share them without copy-on-read growth.
        self._samples = [pickle.dumps(s, protocol=pickle.HIGHEST_PROTOCOL) for s in samples]
        return windows

    def _keep_scenes(self, samples: List[dict]) -> List[dict]:
        """The samples of the scenes named by ``scenes`` (in the file's order)."""
        present = list(dict.fromkeys(s['scene_name'] for s in samples))
        missing = [n for n in self.scenes if n not in present]
        if missing:
            raise ValueError(f'"{self.ann_file}": scenes {missing} are not in the file; its '
                             f'scenes are {present}')
        keep = set(self.scenes)
        return [s for s in samples if s['scene_name'] in keep]

    def _check_pipeline_coverage(self, samples: List[dict], windows: List[dict]) -> None:
        """Show the pipeline steps that look up per-sample data the present samples that have
        vehicles (``check_coverage``: the semantic-GT transform's cache check)."""
        steps = [t for t in getattr(getattr(self, 'pipeline', None), 'transforms', [])
                 if callable(getattr(t, 'check_coverage', None))]
        if not steps:
            return
        vehicles = set(VEHICLE_CATEGORIES)
        tokens = [w['token'] for w in windows
                  if any(a.get('category') in vehicles for a in samples[w['present']]['anns'])]
        for step in steps:
            step.check_coverage(tokens, source=self.ann_file)

    def _sample(self, idx: int) -> dict:
        info = safe_pickle_loads(self._samples[idx], self.ann_file)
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


def _scene_runs(samples: List[dict]) -> List[range]:
    runs, start = [], 0
    for end in range(1, len(samples) + 1):
        if end == len(samples) or samples[end]['scene_token'] != samples[start]['scene_token']:
            runs.append(range(start, end))
            start = end
    return runs


def _calibration_problem(kind: str, mats: np.ndarray) -> np.ndarray:
    """Per matrix, '' or why it is not a valid ``kind`` ('rigid' (N, 4, 4) | 'intrinsic')."""
    why = np.full(len(mats), '', dtype=object)
    finite = np.isfinite(mats).all(axis=(1, 2))
    why[~finite] = 'not finite'
    safe = np.where(finite[:, None, None], mats, 0.0)
    if kind == 'rigid':
        det = np.linalg.det(safe[:, :3, :3])
        bottom = np.abs(safe[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
        bad = finite & ((np.abs(det - 1.0) > 1e-2) | (bottom > 1e-6))
        for i in np.flatnonzero(bad):
            why[i] = (f'not a rigid transform (det of the rotation {det[i]:.4g}, bottom row '
                      f'{safe[i, 3].tolist()})')
    else:
        k = safe[:, :3, :3]
        bad = finite & ((k[:, 0, 0] <= 0) | (k[:, 1, 1] <= 0) | (np.abs(np.linalg.det(k)) < 1e-9))
        for i in np.flatnonzero(bad):
            why[i] = f'singular or without positive focal lengths (fx {k[i, 0, 0]:.4g}, fy ' \
                     f'{k[i, 1, 1]:.4g})'
    return why


def check_calibration(samples: List[dict], ann_file: str) -> None:
    """Raise ValueError (file, sample token, camera, key) for the first invalid calibration or
    pose of the infos: ``ego2global`` / ``lidar2ego`` / per camera ``ego2global`` and ``cam2ego``
    finite and rigid, per camera ``cam2img`` finite with positive focal lengths (each where
    present; absent keys are the loaders' concern). Vectorised: one array per key and camera
    (34k samples x 6 cameras in well under a second)."""
    groups = [(None, key, 'rigid') for key in ('ego2global', 'lidar2ego')]
    cams = sorted({cam for sample in samples for cam in sample.get('cams', {})})
    groups += [(cam, key, kind) for cam in cams for key, kind in
               (('cam2ego', 'rigid'), ('ego2global', 'rigid'), ('cam2img', 'intrinsic'))]
    for cam, key, kind in groups:
        if cam is None:
            pairs = [(s.get('token'), s[key]) for s in samples if s.get(key) is not None]
        else:
            pairs = [(s.get('token'), s['cams'][cam][key]) for s in samples
                     if s.get('cams', {}).get(cam, {}).get(key) is not None]
        if not pairs:
            continue
        where = f'camera {cam} {key}' if cam else key
        need = ((4, 4), ) if kind == 'rigid' else ((3, 3), (4, 4))
        try:
            mats = np.asarray([m for _, m in pairs], dtype=np.float64)
            ok_shape = mats.ndim == 3 and mats.shape[1:] in need
        except (ValueError, TypeError):
            ok_shape = False
        if not ok_shape:
            for token, mat in pairs:
                shape = np.shape(mat)
                if shape not in need:
                    raise ValueError(f'info file "{ann_file}": sample {token}: {where} has shape '
                                     f'{shape}, expected {" or ".join(map(str, need))}')
        if kind == 'intrinsic':
            mats = mats[:, :3, :3]
        why = _calibration_problem(kind, mats)
        bad = np.flatnonzero(why != '')
        if len(bad):
            token = pairs[bad[0]][0]
            raise ValueError(
                f'info file "{ann_file}": sample {token}: {where} is {why[bad[0]]}:\n'
                f'{mats[bad[0]].tolist()}\n({len(bad)} invalid in all). Fix the calibration / '
                'ego poses and recreate the infos.')
