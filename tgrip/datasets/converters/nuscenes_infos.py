"""nuScenes → TGRIP info files (``tgrip_infos_{train,val}.pkl``).

Reads a nuScenes dataroot with the official devkit and writes, per split, one mmengine
``BaseDataset``-format file: ``dict(metainfo=..., data_list=[sample_info, ...])``. Samples are
ordered by scene (in the devkit's split order) and by timestamp inside a scene, so a temporal
window is a run of consecutive entries of one scene.

One ``sample_info``::

    token, scene_token, scene_name, frame_idx (index inside its scene), timestamp (µs),
    prev, next ('' at the scene ends),
    ego2global (4, 4) float64  -- ego pose of the LIDAR_TOP sample_data (the sample's pose)
    lidar2ego (4, 4) float64,
    cams: {CAM_X: dict(img_path (relative to the data root), sample_data_token, timestamp,
                       width, height, cam2ego (4, 4), cam2img (3, 3), ego2global (4, 4))},
    anns: [dict(token, instance_token, category, visibility (1..4), translation (3,) global
                centre, size (3,) w l h, rotation (4,) quaternion w x y z, yaw (global, rad),
                num_lidar_pts, num_radar_pts, prev, next)]

The devkit does the table joins; what is written by hand is only the flattening into arrays.
"""
import os
import os.path as osp
from typing import Dict, List, Optional, Sequence

import numpy as np
from pyquaternion import Quaternion

from tgrip.structures.nuscenes_constants import CAM_ORDER

INFO_VERSION = 1
SPLITS = {
    'v1.0-mini': ('mini_train', 'mini_val'),
    'v1.0-trainval': ('train', 'val'),
}


def pose_to_matrix(translation: Sequence[float], rotation: Sequence[float]) -> np.ndarray:
    """4x4 src2dst matrix from a nuScenes translation (3,) and quaternion (w, x, y, z)."""
    mat = np.eye(4)
    mat[:3, :3] = Quaternion(rotation).rotation_matrix
    mat[:3, 3] = translation
    return mat


def _check_finite(values, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'non-finite values in {what}: {arr.tolist()}')
    return arr


def _camera_info(nusc, sd_token: str) -> dict:
    sd = nusc.get('sample_data', sd_token)
    cs = nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
    pose = nusc.get('ego_pose', sd['ego_pose_token'])
    where = f'sample_data {sd_token} ({sd["filename"]})'
    return dict(
        img_path=sd['filename'],
        sample_data_token=sd_token,
        timestamp=int(sd['timestamp']),
        width=int(sd['width']),
        height=int(sd['height']),
        cam2ego=pose_to_matrix(_check_finite(cs['translation'], f'cam2ego of {where}'),
                               _check_finite(cs['rotation'], f'cam2ego of {where}')),
        cam2img=_check_finite(cs['camera_intrinsic'], f'camera_intrinsic of {where}'),
        ego2global=pose_to_matrix(_check_finite(pose['translation'], f'ego pose of {where}'),
                                  _check_finite(pose['rotation'], f'ego pose of {where}')),
    )


def _annotation_info(nusc, ann_token: str) -> dict:
    ann = nusc.get('sample_annotation', ann_token)
    where = f'sample_annotation {ann_token}'
    rotation = _check_finite(ann['rotation'], f'rotation of {where}')
    return dict(
        token=ann_token,
        instance_token=ann['instance_token'],
        category=ann['category_name'],
        visibility=int(ann['visibility_token']) if ann['visibility_token'] else 0,
        translation=_check_finite(ann['translation'], f'translation of {where}'),
        size=_check_finite(ann['size'], f'size of {where}'),
        rotation=rotation,
        yaw=float(Quaternion(rotation).yaw_pitch_roll[0]),
        num_lidar_pts=int(ann.get('num_lidar_pts', 0)),
        num_radar_pts=int(ann.get('num_radar_pts', 0)),
        prev=ann['prev'],
        next=ann['next'],
    )


def sample_info(nusc, sample: dict, frame_idx: int) -> dict:
    """Flatten one devkit ``sample`` record into a TGRIP sample_info dict."""
    scene = nusc.get('scene', sample['scene_token'])
    missing = [c for c in CAM_ORDER + ('LIDAR_TOP', ) if c not in sample['data']]
    if missing:
        raise KeyError(f'sample {sample["token"]} of {scene["name"]} has no sensor data for '
                       f'{missing}')
    lidar_sd = nusc.get('sample_data', sample['data']['LIDAR_TOP'])
    lidar_cs = nusc.get('calibrated_sensor', lidar_sd['calibrated_sensor_token'])
    lidar_pose = nusc.get('ego_pose', lidar_sd['ego_pose_token'])
    where = f'LIDAR_TOP of sample {sample["token"]}'
    return dict(
        token=sample['token'],
        scene_token=sample['scene_token'],
        scene_name=scene['name'],
        frame_idx=frame_idx,
        timestamp=int(sample['timestamp']),
        prev=sample['prev'],
        next=sample['next'],
        ego2global=pose_to_matrix(_check_finite(lidar_pose['translation'], where),
                                  _check_finite(lidar_pose['rotation'], where)),
        lidar2ego=pose_to_matrix(lidar_cs['translation'], lidar_cs['rotation']),
        cams={cam: _camera_info(nusc, sample['data'][cam]) for cam in CAM_ORDER},
        anns=[_annotation_info(nusc, tok) for tok in sample['anns']],
    )


def scene_samples(nusc, scene: dict) -> List[dict]:
    """The samples of a scene in time order, following the ``next`` links."""
    samples, token = [], scene['first_sample_token']
    while token:
        sample = nusc.get('sample', token)
        samples.append(sample)
        token = sample['next']
    return sorted(samples, key=lambda s: s['timestamp'])


def create_nuscenes_infos(data_root: str,
                          version: str = 'v1.0-trainval',
                          out_dir: Optional[str] = None,
                          prefix: str = 'tgrip_infos',
                          nusc=None,
                          progress: bool = True) -> Dict[str, str]:
    """Write ``{out_dir}/{prefix}_{train,val}.pkl`` and return ``{split: path}``.

    Args:
        data_root: nuScenes root holding ``<version>/`` tables and ``samples/``.
        version: ``v1.0-mini`` (splits mini_train / mini_val) or ``v1.0-trainval``.
        out_dir: where to write (default: ``data_root``).
        nusc: an already loaded ``NuScenes`` (optional, saves the table loading).
    """
    import mmengine
    from mmengine.utils import ProgressBar
    from nuscenes.nuscenes import NuScenes
    from nuscenes.utils.splits import create_splits_scenes

    if version not in SPLITS:
        raise ValueError(f'version must be one of {sorted(SPLITS)}, got "{version}"')
    table_dir = osp.join(data_root, version)
    if not osp.isdir(table_dir):
        raise FileNotFoundError(f'no nuScenes tables at "{table_dir}"; expected the layout '
                                f'<data_root>/{version}/*.json (see README, "Real data")')
    nusc = nusc or NuScenes(version=version, dataroot=data_root, verbose=False)
    out_dir = out_dir or data_root
    os.makedirs(out_dir, exist_ok=True)
    split_scenes = create_splits_scenes()
    by_name = {s['name']: s for s in nusc.scene}

    written = {}
    for split, split_name in zip(('train', 'val'), SPLITS[version]):
        scenes = [by_name[n] for n in split_scenes[split_name] if n in by_name]
        data_list = []
        bar = ProgressBar(len(scenes)) if progress and scenes else None
        for scene in scenes:
            for idx, sample in enumerate(scene_samples(nusc, scene)):
                data_list.append(sample_info(nusc, sample, idx))
            if bar is not None:
                bar.update()
        if bar is not None:
            bar.file.write('\n')  # ProgressBar leaves the cursor on its line
        metainfo = dict(dataset='nuScenes', version=version, split=split,
                        cam_order=list(CAM_ORDER), info_version=INFO_VERSION,
                        num_scenes=len(scenes))
        path = osp.join(out_dir, f'{prefix}_{split}.pkl')
        tmp = f'{path}.tmp-{os.getpid()}'
        mmengine.dump(dict(metainfo=metainfo, data_list=data_list), tmp, file_format='pkl')
        os.replace(tmp, path)  # never leave a half-written info file behind
        written[split] = path
    return written
