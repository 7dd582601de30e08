"""The synthetic demo dataroot (tgrip.datasets.synthetic), checked with the unmodified devkit.

Geometry checks are independent of the renderer: boxes come from the devkit
(``get_sample_data`` / ``view_points``) and occlusion is judged from projected box hulls.
"""
import hashlib
import json
import importlib.util
import os
import os.path as osp
import subprocess
import sys

import cv2
import numpy as np
import pytest
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud
from nuscenes.utils.geometry_utils import BoxVisibility, points_in_box, view_points
from nuscenes.utils.splits import create_splits_scenes
from pyquaternion import Quaternion

from conftest import REPO_ROOT
from tgrip.datasets.synthetic import generate_demo_dataroot, split_scene_names, visibility_token

ARGS = dict(scenes=2, samples=8, seed=0, image_scale=0.25)
TABLES = ('category', 'attribute', 'visibility', 'instance', 'sensor', 'calibrated_sensor',
          'ego_pose', 'log', 'scene', 'sample', 'sample_data', 'sample_annotation', 'map')
CAMS = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_BACK_RIGHT', 'CAM_BACK', 'CAM_BACK_LEFT',
        'CAM_FRONT_LEFT')
REQUIRED = ('vehicle.car', 'vehicle.truck', 'vehicle.bus.rigid', 'vehicle.construction',
            'vehicle.motorcycle', 'vehicle.bicycle', 'vehicle.trailer',
            'vehicle.emergency.police', 'human.pedestrian.adult')
EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
         (0, 4), (1, 5), (2, 6), (3, 7))
NEAR = 0.1


@pytest.fixture(scope='module')
def generated(tmp_path_factory):
    root = tmp_path_factory.mktemp('synthetic') / 'demo'
    summary = generate_demo_dataroot(str(root), **ARGS)
    return str(root), summary


@pytest.fixture(scope='module')
def nusc(generated):
    return NuScenes('v1.0-mini', dataroot=generated[0], verbose=False)


def _tree_hashes(root):
    out = {}
    for d, _, files in os.walk(root):
        for f in files:
            p = osp.join(d, f)
            with open(p, 'rb') as fh:
                out[osp.relpath(p, root)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def _clipped_hull(corners, K):
    """Projected convex hull (k, 2) float32 of a camera-frame box (3, 8) clipped to z >= NEAR."""
    pts = [corners[:, i] for i in range(8) if corners[2, i] >= NEAR]
    for a, b in EDGES:
        za, zb = corners[2, a], corners[2, b]
        if (za >= NEAR) != (zb >= NEAR):
            pts.append(corners[:, a] + (NEAR - za) / (zb - za) * (corners[:, b] - corners[:, a]))
    if len(pts) < 3:
        return None
    uv = view_points(np.stack(pts, 1), K, normalize=True)[:2].T.astype(np.float32)
    return cv2.convexHull(uv).reshape(-1, 2)


def _overlap(h1, h2):
    if h1 is None or h2 is None:
        return 0.0
    return cv2.intersectConvexConvex(h1, h2)[0]


def _image_rect(sd):
    w, h = sd['width'], sd['height']
    return np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)


def _camera_views(nusc, sample):
    """Per camera: (sample_data, K, {ann_token: camera-frame corners (3, 8)}, extra occluders).

    Extra occluders are boxes of instances that skip this sample (an annotation gap): their
    position is interpolated from the neighbouring annotations, they are still drawn."""
    extra = []
    for ann in nusc.sample_annotation:
        if ann['next']:
            nxt = nusc.get('sample_annotation', ann['next'])
            s0 = nusc.get('sample', ann['sample_token'])
            s1 = nusc.get('sample', nxt['sample_token'])
            t0, t1, t = s0['timestamp'], s1['timestamp'], sample['timestamp']
            if s0['next'] != s1['token'] and t0 < t < t1:
                box = nusc.get_box(ann['token'])
                a = (t - t0) / (t1 - t0)
                box.center = ((1 - a) * np.array(ann['translation'])
                              + a * np.array(nxt['translation']))
                extra.append(box)
    views = {}
    for cam in CAMS:
        sd = nusc.get('sample_data', sample['data'][cam])
        _, boxes, K = nusc.get_sample_data(sd['token'], box_vis_level=BoxVisibility.NONE)
        cs = nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
        pose = nusc.get('ego_pose', sd['ego_pose_token'])
        occ = []
        for box in extra:
            b = box.copy()
            b.translate(-np.array(pose['translation']))
            b.rotate(Quaternion(pose['rotation']).inverse)
            b.translate(-np.array(cs['translation']))
            b.rotate(Quaternion(cs['rotation']).inverse)
            occ.append(b.corners())
        views[cam] = (sd, K, {b.token: b.corners() for b in boxes}, occ)
    return views


# --- 1. the devkit loads it ----------------------------------------------------------------------
def test_devkit_loads_tables_files_and_splits(generated, nusc):
    root, summary = generated
    for t in TABLES:
        assert osp.isfile(osp.join(root, 'v1.0-mini', f'{t}.json'))
    assert len(nusc.scene) == 2 and len(nusc.sample) == 16
    assert nusc.map and all(osp.isfile(osp.join(root, m['filename'])) for m in nusc.map)
    assert {lg['token'] for lg in nusc.log} == {t for m in nusc.map for t in m['log_tokens']}
    splits = create_splits_scenes()
    names = [s['name'] for s in nusc.scene]
    assert names == summary['scenes']['train'] + summary['scenes']['val']
    assert summary['scenes'] == {'train': ['scene-0061'], 'val': ['scene-0103']}
    assert all(n in splits['mini_train'] for n in summary['scenes']['train'])
    assert all(n in splits['mini_val'] for n in summary['scenes']['val'])
    n_boxes = 0
    for sample in nusc.sample:
        assert set(sample['data']) == set(CAMS) | {'LIDAR_TOP'}
        for cam in CAMS:
            path, boxes, K = nusc.get_sample_data(sample['data'][cam])
            sd = nusc.get('sample_data', sample['data'][cam])
            assert (sd['width'], sd['height']) == (400, 225)
            assert cv2.imread(path).shape == (225, 400, 3)
            n_boxes += len(boxes)
    assert n_boxes > 100
    # intrinsics are the real rig's, scaled by image_scale
    cs = nusc.get('calibrated_sensor', nusc.get('sample_data', nusc.sample[0]['data']['CAM_FRONT'])
                  ['calibrated_sensor_token'])
    np.testing.assert_allclose(np.array(cs['camera_intrinsic'])[:2],
                               [[1266.417203046554 / 4, 0, 816.2670197447984 / 4],
                                [0, 1266.417203046554 / 4, 491.50706579294757 / 4]])


def test_lidar_points_match_num_lidar_pts(nusc):
    for sample in nusc.sample[::5]:
        sd_token = sample['data']['LIDAR_TOP']
        path, boxes, _ = nusc.get_sample_data(sd_token)
        pc = LidarPointCloud.from_file(path)
        assert pc.points.shape[0] == 4 and pc.points.shape[1] > 1000
        assert np.all(np.isfinite(pc.points))
        for box in boxes:
            ann = nusc.get('sample_annotation', box.token)
            assert int(points_in_box(box, pc.points[:3]).sum()) == ann['num_lidar_pts']
            assert ann['num_radar_pts'] == 0


def test_ego_poses_are_6dof_on_flat_ground_at_2hz(nusc):
    pitches, rolls = [], []
    for sd in nusc.sample_data:
        pose = nusc.get('ego_pose', sd['ego_pose_token'])
        assert pose['translation'][2] == 0.0 and pose['timestamp'] == sd['timestamp']
        R = Quaternion(pose['rotation']).rotation_matrix
        pitches.append(np.degrees(np.arcsin(-R[2, 0])))
        rolls.append(np.degrees(np.arctan2(R[2, 1], R[2, 2])))
    assert 0.05 < np.max(np.abs(pitches)) <= 0.5 and 0.05 < np.max(np.abs(rolls)) <= 0.5
    for sample in nusc.sample:
        if sample['next']:
            assert nusc.get('sample', sample['next'])['timestamp'] - sample['timestamp'] == 500000


# --- 2. projected centres land on the vehicle's colour -------------------------------------------
def _chroma_cos(a, b):
    """Cosine between the chroma (RGB minus its grey mean) of two colours: shading, haze and
    JPEG scale the chroma but keep its direction; 0 for a grey pixel."""
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(a @ b / (na * nb)) if na > 6 and nb > 6 else 0.0


def _chroma_match(pixel, color):
    return _chroma_cos(pixel, color) > 0.9


def test_projected_centres_hit_the_vehicle_colour(generated, nusc):
    instances = generated[1]['instances']
    checked = negatives = 0
    for sample in nusc.sample:
        for cam, (sd, K, corners, extra) in _camera_views(nusc, sample).items():
            img = cv2.imread(osp.join(generated[0], sd['filename']))[:, :, ::-1].astype(float)
            _, boxes, _ = nusc.get_sample_data(sd['token'], box_vis_level=BoxVisibility.ALL)
            for box in boxes:
                ann = nusc.get('sample_annotation', box.token)
                if not ann['category_name'].startswith('vehicle.') or \
                        ann['visibility_token'] != '4' or np.linalg.norm(box.center) > 40:
                    continue
                if min(box.wlh) * K[0, 0] / box.center[2] < 10:   # too thin to hit reliably
                    continue
                c = view_points(box.center[:, None], K, normalize=True)[:2, 0]
                if not (2 <= c[0] < sd['width'] - 2 and 2 <= c[1] < sd['height'] - 2):
                    continue
                # skip centres that a nearer box may cover (its hull contains the centre)
                covered = False
                for tok, oc in list(corners.items()) + [(None, e) for e in extra]:
                    if tok == box.token or oc[2].max() < NEAR or oc[2].min() >= box.center[2]:
                        continue
                    hull = _clipped_hull(oc, K)
                    if hull is not None and cv2.pointPolygonTest(
                            hull, (float(c[0]), float(c[1])), False) >= 0:
                        covered = True
                        break
                if covered:
                    continue
                u, v = int(round(c[0])), int(round(c[1]))
                pixel = np.median(img[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3), axis=0)
                own = instances[ann['instance_token']]['colors']
                assert any(_chroma_match(pixel, col) for col in own), (sd['filename'], ann)
                checked += 1
                # the check is discriminative: other vehicles' distinct colours do not match
                for info in instances.values():
                    cols = info['colors']
                    if info['category'].startswith('vehicle.') and all(
                            _chroma_cos(a, b) < 0.5 for a in cols for b in own):
                        assert not any(_chroma_match(pixel, col) for col in cols)
                        negatives += 1
    assert checked >= 10 and negatives >= 10 * checked


# --- 3. visibility from what is really drawn -----------------------------------------------------
def test_fully_hidden_vehicle_gets_token_1_and_clear_ones_token_4(generated, nusc):
    """Judged from devkit box hulls: a vehicle whose projection lies (2 px margin) inside that of
    a nearer truck / bus / trailer in every camera it appears in is hidden (these classes are
    drawn solid at the back); a box whose hull overlaps no other box is fully visible."""
    solid = ('vehicle.truck', 'vehicle.bus.rigid', 'vehicle.trailer')
    hidden = {s['token']: [] for s in nusc.scene}
    clear = 0
    for sample in nusc.sample:
        views = _camera_views(nusc, sample)
        hulls = {cam: {tok: _clipped_hull(c, K) for tok, c in corners.items()}
                 for cam, (sd, K, corners, extra) in views.items()}
        ego_xy = np.array(nusc.get('ego_pose', views['CAM_FRONT'][0]['ego_pose_token'])
                          ['translation'][:2])
        for ann_token in sample['anns']:
            ann = nusc.get('sample_annotation', ann_token)
            in_view, overlaps, hidden_everywhere = False, False, True
            for cam, (sd, K, corners, extra) in views.items():
                own = hulls[cam][ann_token]
                if _overlap(own, _image_rect(sd)) <= 0:
                    continue
                in_view = True
                cz = corners[ann_token][2]
                uv = view_points(corners[ann_token], K, normalize=True)[:2].T
                inside = cz.min() > 0.5 and np.all((uv >= 0) & (uv <= [sd['width'], sd['height']]))
                hidden_here = False
                for tok, oc in corners.items():
                    if tok == ann_token:
                        continue
                    if _overlap(own, hulls[cam][tok]) > 0.5:
                        overlaps = True
                    if inside and nusc.get('sample_annotation', tok)['category_name'] in solid \
                            and oc[2].min() > NEAR and oc[2].max() < cz.min() and all(
                                cv2.pointPolygonTest(hulls[cam][tok], (float(p[0]), float(p[1])),
                                                     True) >= 2 for p in uv):
                        hidden_here = True
                for oc in extra:
                    if _overlap(own, _clipped_hull(oc, K)) > 0.5:
                        overlaps = True
                hidden_everywhere &= hidden_here
            if not in_view:
                assert ann['visibility_token'] == '1'   # projects into no camera
                continue
            if hidden_everywhere and ann['category_name'].startswith('vehicle.'):
                assert ann['visibility_token'] == '1', ann
                hidden[sample['scene_token']].append(ann)
            if not overlaps and np.linalg.norm(np.array(ann['translation'][:2]) - ego_xy) < 45:
                assert ann['visibility_token'] == '4', ann
                assert ann['num_lidar_pts'] > 0
                clear += 1
    # every scene has the car hidden behind the truck: no pixel, no lidar point
    for anns in hidden.values():
        full = [a for a in anns if a['num_lidar_pts'] == 0]
        assert full and {a['token'] for a in full} <= set(generated[1]['fully_hidden'])
    assert clear >= 20
    tokens = {a['visibility_token'] for a in nusc.sample_annotation}
    assert tokens == {'1', '2', '3', '4'}


def test_visibility_token_thresholds():
    assert [visibility_token(f) for f in (0.0, 0.39, 0.4, 0.59, 0.6, 0.79, 0.8, 1.0)] == \
        ['1', '1', '2', '2', '3', '3', '4', '4']


# --- 4. determinism ------------------------------------------------------------------------------
def test_same_seed_same_bytes_other_seed_differs(generated, tmp_path):
    # the same bytes again, the two scenes rendered by two worker processes this time
    again = generate_demo_dataroot(str(tmp_path / 'again'), **ARGS, workers=2)
    assert _tree_hashes(generated[0]) == _tree_hashes(again['out'])
    assert {k: v for k, v in again.items() if k not in ('out', 'seconds')} == \
        {k: v for k, v in generated[1].items() if k not in ('out', 'seconds')}
    tiny = dict(scenes=1, samples=2, image_scale=0.1)        # a cheap pair for the seed check
    h0 = _tree_hashes(generate_demo_dataroot(str(tmp_path / 's0'), seed=0, **tiny)['out'])
    h1 = _tree_hashes(generate_demo_dataroot(str(tmp_path / 's1'), seed=1, **tiny)['out'])
    assert h0 != h1
    for name in ('sample_annotation.json', 'ego_pose.json'):
        assert h0[f'v1.0-mini/{name}'] != h1[f'v1.0-mini/{name}']
    jpgs0 = {h for p, h in h0.items() if p.endswith('.jpg')}
    assert jpgs0 and not jpgs0 & {h for p, h in h1.items() if p.endswith('.jpg')}
    assert sorted(os.listdir(tmp_path)) == ['again', 's0', 's1']      # no temporary folders


def test_workers_merge_in_scene_order(tmp_path):
    """5 scenes, 4 of them in one location (one map record built from the drivable masks of
    scenes rendered by different workers): the files do not depend on the worker count."""
    tiny = dict(scenes=5, samples=2, image_scale=0.1)
    one = generate_demo_dataroot(str(tmp_path / 'one'), **tiny, workers=1)
    three = generate_demo_dataroot(str(tmp_path / 'three'), **tiny, workers=3)
    assert _tree_hashes(one['out']) == _tree_hashes(three['out'])
    with open(osp.join(three['out'], 'v1.0-mini', 'map.json')) as f:
        maps = json.load(f)
    assert sorted(len(m['log_tokens']) for m in maps) == [1, 4]


# --- 5. content and links ------------------------------------------------------------------------
def test_categories_attributes_and_pedestrians(generated, nusc):
    cats = {a['category_name'] for a in nusc.sample_annotation}
    assert set(REQUIRED) <= cats
    attrs = {nusc.get('attribute', t)['name'] for a in nusc.sample_annotation
             for t in a['attribute_tokens']}
    assert {'vehicle.moving', 'vehicle.parked', 'pedestrian.moving', 'cycle.with_rider'} <= attrs
    for a in nusc.sample_annotation:
        assert len(a['attribute_tokens']) == 1 and a['num_radar_pts'] == 0
        w, l, h = a['size']
        assert a['translation'][2] == pytest.approx(h / 2)
        q = np.array(a['rotation'])
        assert q[1] == 0 and q[2] == 0 and np.linalg.norm(q) == pytest.approx(1)
    length = {c: np.mean([a['size'][1] for a in nusc.sample_annotation
                          if a['category_name'] == c])
              for c in ('vehicle.car', 'vehicle.bus.rigid', 'human.pedestrian.adult')}
    assert length['vehicle.bus.rigid'] > 2 * length['vehicle.car']
    assert length['vehicle.car'] > 4 * length['human.pedestrian.adult']
    # objects enter and leave the annotated area during a scene
    n = {s['token']: s['nbr_samples'] for s in nusc.scene}

    def scene_of(inst):
        first = nusc.get('sample_annotation', inst['first_annotation_token'])
        return nusc.get('sample', first['sample_token'])['scene_token']
    partial = [i for i in nusc.instance if i['nbr_annotations'] < n[scene_of(i)]]
    assert len(partial) >= 5


def test_prev_next_chains(nusc):
    for scene in nusc.scene:
        tokens, tok, prev = [], scene['first_sample_token'], ''
        while tok:
            s = nusc.get('sample', tok)
            assert s['prev'] == prev and s['scene_token'] == scene['token']
            tokens.append(tok)
            prev, tok = tok, s['next']
        assert len(tokens) == scene['nbr_samples'] and tokens[-1] == scene['last_sample_token']
        for cam in CAMS + ('LIDAR_TOP',):
            sd = nusc.get('sample_data', nusc.get('sample', tokens[0])['data'][cam])
            assert sd['prev'] == ''
            for s_tok in tokens[1:]:
                nxt = nusc.get('sample_data', sd['next'])
                assert nxt['prev'] == sd['token'] and nxt['sample_token'] == s_tok
                assert nxt['is_key_frame'] and nxt['timestamp'] - sd['timestamp'] == 500000
                sd = nxt
            assert sd['next'] == ''
    gaps = 0
    for inst in nusc.instance:
        tok, prev, count, last_ts = inst['first_annotation_token'], '', 0, -1
        while tok:
            a = nusc.get('sample_annotation', tok)
            assert a['prev'] == prev and a['instance_token'] == inst['token']
            ts = nusc.get('sample', a['sample_token'])['timestamp']
            assert ts > last_ts
            gaps += last_ts >= 0 and ts - last_ts > 500000
            count, prev, tok, last_ts = count + 1, tok, a['next'], ts
        assert count == inst['nbr_annotations'] and prev == inst['last_annotation_token']
    assert gaps >= 1   # the documented annotation gap (same instance, chain spans the gap)
    assert sum(i['nbr_annotations'] for i in nusc.instance) == len(nusc.sample_annotation)


# --- arguments, atomic writes, CLI ---------------------------------------------------------------
def test_split_sizes():
    assert split_scene_names(4) == {'train': ['scene-0061', 'scene-0553', 'scene-0655'],
                                    'val': ['scene-0103']}
    for s in range(1, 11):
        names = split_scene_names(s)
        assert len(names['val']) == max(1, s // 4) and len(names['train']) == s - max(1, s // 4)


@pytest.mark.parametrize('kwargs', [dict(scenes=0), dict(scenes=11), dict(samples=1),
                                    dict(samples=41), dict(image_scale=0.0), dict(image_scale=2),
                                    dict(seed=-1), dict(scenes=2.0), dict(workers=0)])
def test_bad_arguments(tmp_path, kwargs):
    with pytest.raises(ValueError):
        generate_demo_dataroot(str(tmp_path / 'x'), **kwargs)
    assert not os.listdir(tmp_path)


def test_refuses_to_overwrite_and_force_replaces(tmp_path):
    tiny = dict(scenes=1, samples=2, image_scale=0.1)
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'keep.txt').write_text('x')
    with pytest.raises(FileExistsError):
        generate_demo_dataroot(str(junk), **tiny)
    with pytest.raises(FileExistsError):       # --force only replaces a dataroot
        generate_demo_dataroot(str(junk), force=True, **tiny)
    assert (junk / 'keep.txt').exists()
    out = tmp_path / 'demo'
    generate_demo_dataroot(str(out), **tiny)
    with pytest.raises(FileExistsError):
        generate_demo_dataroot(str(out), **tiny)
    generate_demo_dataroot(str(out), force=True, **dict(tiny, seed=3))
    assert NuScenes('v1.0-mini', dataroot=str(out), verbose=False).scene[0]['name'] == 'scene-0103'
    assert sorted(os.listdir(tmp_path)) == ['demo', 'junk']


def test_cli_from_another_directory(tmp_path, monkeypatch, capsys):
    script = osp.join(REPO_ROOT, 'tools', 'make_demo_data.py')
    args = ['--out', 'd', '--scenes', '1', '--samples', '2', '--image-scale', '0.1']
    r = subprocess.run([sys.executable, script] + args, cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'annotations' in r.stdout and 'vehicle.car' in r.stdout
    assert osp.isfile(tmp_path / 'd' / 'v1.0-mini' / 'scene.json')
    # the same script in-process (no second interpreter start-up)
    spec = importlib.util.spec_from_file_location('make_demo_data', script)
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    monkeypatch.chdir(tmp_path)
    assert cli.main(args + ['--skip-existing']) == 0 and 'skipped' in capsys.readouterr().out
    assert cli.main(args + ['--skip-existing', '--seed', '5']) == 2
    assert 'other arguments' in capsys.readouterr().err
    assert cli.main(args) == 2 and 'not empty' in capsys.readouterr().err
    assert cli.main(['--out', 'd2', '--scenes', '12']) == 2
    assert 'scenes must be' in capsys.readouterr().err and not osp.exists(tmp_path / 'd2')


def test_import_does_not_pull_torch():
    """The generator's own import closure is numpy / OpenCV only. ``tgrip.datasets`` is replaced
    by a bare namespace so that only this package's imports are judged (the parent package
    registers torch datasets)."""
    code = ('import sys, types, os.path as osp; import tgrip; '
            'pkg = types.ModuleType("tgrip.datasets"); '
            'pkg.__path__ = [osp.join(osp.dirname(tgrip.__file__), "datasets")]; '
            'sys.modules["tgrip.datasets"] = pkg; '
            'import tgrip.datasets.synthetic as s; '
            'assert "torch" not in sys.modules, "torch imported"; print(s.__all__)')
    r = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert 'generate_demo_dataroot' in r.stdout
