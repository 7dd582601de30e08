"""Tests of the GenerateBEVTargets transform on hand-made sample_info dicts."""
import cv2
import numpy as np
import pytest

from tgrip.datasets.transforms.generate_bev_targets import GenerateBEVTargets
from tgrip.geometry import (bev_grid_size, bev_sample_points, metric_to_cell, rigid_from_quaternion,
                            rigid_from_yaw, yaw_only)
from tgrip.registry import TRANSFORMS

LONG = dict(xbound=(-50, 50, 0.5), ybound=(-50, 50, 0.5), zbound=(-10, 10, 20))
SHORT = dict(xbound=(-15, 15, 0.15), ybound=(-15, 15, 0.15), zbound=(-10, 10, 20))
CAR = (1.9, 4.5, 1.6)


def make_ann(token, instance, center, wlh=CAR, yaw=0.0, category='vehicle.car', visibility=4):
    return dict(token=token, instance_token=instance, category=category, visibility=visibility,
                translation=np.asarray(center, dtype=np.float64),
                size=np.asarray(wlh, dtype=np.float64),
                rotation=np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]), yaw=yaw,
                num_lidar_pts=10, num_radar_pts=0, prev='', next='')


def make_results(frames, present=None, present_idx=1, bev_aug=None, ego2globals=None):
    """frames: list (T_out) of annotation lists; poses default to ``present`` for every frame."""
    present = np.eye(4) if present is None else present
    infos = []
    for i, anns in enumerate(frames):
        pose = present if ego2globals is None else ego2globals[i]
        infos.append(dict(token=f'sample{i}', scene_token='scene0', timestamp=i * 500000,
                          ego2global=np.array(pose, dtype=np.float64), anns=anns))
    results = dict(output_infos=infos, present_ego2global=np.array(present, dtype=np.float64),
                   token=f'sample{present_idx}')
    if bev_aug is not None:
        results['bev_aug'] = bev_aug
    return results


def run(frames, grid=LONG, **kwargs):
    ctor = {k: kwargs.pop(k) for k in list(kwargs)
            if k in ('min_visibility', 'categories', 'yaw_only', 'centerness_sigma')}
    results = dict(make_results(frames, **kwargs), bev_grid=grid)
    return GenerateBEVTargets(**ctor).transform(results)


def centroid(mask):
    rows, cols = np.nonzero(mask)
    return np.array([rows.mean(), cols.mean()])


def mask_iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / max((a | b).sum(), 1)


def test_build_from_registry_and_shapes():
    t = TRANSFORMS.build(dict(type='GenerateBEVTargets'))
    assert isinstance(t, GenerateBEVTargets)
    out = t(dict(make_results([[make_ann('a0', 'i0', [10, 5, 0])]] * 6), bev_grid=LONG))
    h, w = bev_grid_size(LONG)
    assert out['gt_segmentation'].shape == (6, h, w) and out['gt_segmentation'].dtype == np.uint8
    assert out['gt_instance'].shape == (6, h, w) and out['gt_instance'].dtype == np.int32
    assert out['gt_centerness'].shape == (6, h, w) and out['gt_centerness'].dtype == np.float32
    assert out['gt_offset'].shape == (6, 2, h, w) and out['gt_offset'].dtype == np.float32
    assert out['gt_flow'].shape == (6, 2, h, w) and out['gt_flow'].dtype == np.float32
    assert out['gt_visibility'].shape == (6, h, w)
    assert out['gt_instance_tokens'] == ['i0']
    assert out['gt_ann_tokens'][3] == ['a0']
    assert 'GenerateBEVTargets' in repr(t)


@pytest.mark.parametrize('grid, x, y', [(LONG, 20.0, 0.0), (LONG, -7.3, 10.0), (SHORT, 5.0, 0.0),
                                        (SHORT, -3.1, 4.2)])
def test_single_box_position(grid, x, y):
    h, w = bev_grid_size(grid)
    # Present pose: somewhere in the world, rotated; place the box at ego (x, y).
    present = rigid_from_yaw([300.0, -120.0, 1.0], 0.8)
    world = present @ np.array([x, y, 0.5, 1.0])
    ann = make_ann('a0', 'i0', world[:3], yaw=0.8 + 0.2)
    out = run([[ann]] * 6, grid=grid, present=present)
    seg = out['gt_segmentation'][1]
    assert seg.sum() > 0
    expected = metric_to_cell([x, y], grid)
    np.testing.assert_allclose(centroid(seg), expected, atol=0.5)
    assert (centroid(seg)[0] < h / 2) == (x > 0)  # row 0 is the front
    if y != 0:
        assert (centroid(seg)[1] < w / 2) == (y > 0)  # column 0 is the left
    if grid is LONG and x == 20.0:
        assert abs(centroid(seg)[0] - 59) <= 0.5
    # Centerness peaks at the box centre with value ~1.
    heat = out['gt_centerness'][1]
    peak = np.unravel_index(np.argmax(heat), heat.shape)
    assert np.abs(np.array(peak) - expected).max() <= 0.5 + 1e-9
    assert heat.max() > 0.97


@pytest.mark.parametrize('grid, lo, hi', [(LONG, 1.25, 1.55), (SHORT, 1.05, 1.18)])
def test_drawn_area_inflation(grid, lo, hi):
    # The authors' GT: rounding + inclusive fill draws ~half a cell more on every side
    # (1.32-1.37x at 0.5 m, 1.09-1.14x at 0.15 m over nuScenes' mix of vehicle sizes).
    rng = np.random.default_rng(0)
    span = 0.8 * grid['xbound'][1]
    anns = [make_ann(f'a{k}', f'i{k}', [*rng.uniform(-span, span, 2), 0.0],
                     yaw=rng.uniform(-np.pi, np.pi)) for k in range(60)]
    res = grid['xbound'][2]
    ratios = []
    for ann in anns:
        seg = run([[ann]], grid=grid, present_idx=0)['gt_segmentation'][0]
        ratios.append(seg.sum() * res * res / (CAR[0] * CAR[1]))
    assert lo < np.mean(ratios) < hi


def test_overwrite_order():
    a = make_ann('a', 'ia', [10.0, 0.0, 0.0], wlh=(3, 8, 2))
    b = make_ann('b', 'ib', [12.0, 1.0, 0.0], wlh=(3, 8, 2), yaw=0.4)
    out = run([[a, b]], present_idx=0)
    only_b = run([[b]], present_idx=0)['gt_segmentation'][0]
    inst = out['gt_instance'][0]
    np.testing.assert_array_equal(inst == 2, only_b == 1)
    assert (inst == 1).sum() > 0
    # Offsets of each cell belong to the object drawn last there.
    c_b = metric_to_cell([12.0, 1.0], LONG)  # mean of b's corners = its centre
    r, c = np.argwhere(inst == 2)[0]
    assert out['gt_offset'][0, 0, r, c] == np.round(c_b[0] - r)
    assert out['gt_offset'][0, 1, r, c] == np.round(c_b[1] - c)


def test_offsets_channels_and_ignore():
    ann = make_ann('a0', 'i0', [20.3, -5.2, 0.0], wlh=(2.5, 6.0, 2.0), yaw=0.3)
    out = run([[ann]], present_idx=0)
    inst, off = out['gt_instance'][0], out['gt_offset'][0]
    centre = metric_to_cell([20.3, -5.2], LONG)
    rows, cols = np.nonzero(inst)
    np.testing.assert_array_equal(off[0, rows, cols], np.round(centre[0] - rows))  # d_row
    np.testing.assert_array_equal(off[1, rows, cols], np.round(centre[1] - cols))  # d_col
    assert np.all(off[:, inst == 0] == 255)
    # Centerness is the full-grid Gaussian (sigma 3 cells) around the unrounded centre.
    rr, cc = np.meshgrid(np.arange(inst.shape[0]), np.arange(inst.shape[1]), indexing='ij')
    full = np.exp(-((rr - centre[0])**2 + (cc - centre[1])**2) / (2 * 3.0**2))
    np.testing.assert_allclose(out['gt_centerness'][0], full, atol=1e-6)


def test_moving_box_flow_ids_and_leaving():
    v = 2.3  # metres per frame along +x
    frames = []
    for i in range(6):
        anns = [make_ann(f'm{i}', 'mover', [-10.0 + v * i, 3.1, 0.0], yaw=0.05)]
        if i >= 2:  # appears at frame 2
            anns.append(make_ann(f'n{i}', 'newcomer', [5.0, -12.0 - 1.1 * i, 0.0], yaw=1.2))
        # leaves the front of the grid: fully outside from frame 3 on
        anns.append(make_ann(f'l{i}', 'leaver', [44.0 + 3.5 * i, -20.0, 0.0], yaw=0.1))
        if i in (0, 1, 3, 4):  # a gap at frame 2, gone at 5
            anns.append(make_ann(f'g{i}', 'gappy', [-20.0, -20.0 + 0.7 * i, 0.0], yaw=-0.4))
        frames.append(anns)
    out = run(frames)
    inst, flow = out['gt_instance'], out['gt_flow']
    tokens = out['gt_instance_tokens']
    assert tokens == ['mover', 'leaver', 'gappy', 'newcomer']  # first-seen order
    ids = {tok: k + 1 for k, tok in enumerate(tokens)}
    for i in range(6):
        for tok, k in ids.items():
            cells = np.argwhere(inst[i] == k)
            if len(cells) == 0:
                continue
            ref = i - 1 if i > 0 else i
            prev = np.argwhere(inst[ref] == k)
            f = flow[i][:, cells[:, 0], cells[:, 1]]  # (2, n): (d_col, d_row)
            if len(prev) == 0:
                assert np.all(f == 255), (tok, i)
                continue
            target = np.round(prev.mean(axis=0))  # (row, col) of the centroid at i-1
            np.testing.assert_array_equal(cells[:, 1] + f[0], target[1])
            np.testing.assert_array_equal(cells[:, 0] + f[1], target[0])
        assert np.all(flow[i][:, inst[i] == 0] == 255)
    # The mover: present in all frames, moving forward = towards row 0 by v / res cells per frame.
    rows = [centroid(inst[i] == ids['mover'])[0] for i in range(6)]
    np.testing.assert_allclose(np.diff(rows), -v / 0.5, atol=0.6)
    for i in range(1, 6):  # mean backward flow = the motion, pointing to the rear (+rows)
        d_row = flow[i, 1][inst[i] == ids['mover']].mean()
        assert abs(d_row - v / 0.5) <= 1.0  # centroid rounding + rasterisation
    # First appearance and gaps are ignored.
    assert np.all(flow[2][:, inst[2] == ids['newcomer']] == 255)
    assert (inst[2] == ids['gappy']).sum() == 0
    assert np.all(flow[3][:, inst[3] == ids['gappy']] == 255)
    assert np.all(flow[4][:, inst[4] == ids['gappy']] != 255)
    # The leaver: clipped then gone, without breaking anything.
    counts = [(inst[i] == ids['leaver']).sum() for i in range(6)]
    assert counts[0] > counts[1] > 0 and counts[3:] == [0, 0, 0]
    assert out['gt_ann_tokens'][4][ids['leaver'] - 1] == 'l4'  # annotated, not drawn
    assert np.isfinite(out['gt_centerness']).all() and np.isfinite(flow).all()


def test_categories_and_visibility():
    anns = [
        make_ann('car1', 'c1', [10, 0, 0], visibility=1),
        make_ann('car4', 'c4', [-10, 0, 0], visibility=4),
        make_ann('truck2', 't2', [0, 15, 0], wlh=(2.5, 8, 3), category='vehicle.truck',
                 visibility=2),
        make_ann('ped', 'p', [0, -10, 0], wlh=(0.7, 0.7, 1.8), category='human.pedestrian.adult'),
        make_ann('cone', 'k', [5, -5, 0], wlh=(0.4, 0.4, 1.0),
                 category='movable_object.trafficcone'),
    ]
    out = run([anns], present_idx=0)
    assert out['gt_instance_tokens'] == ['c1', 'c4', 't2']
    assert out['gt_instance_categories'] == ['vehicle.car', 'vehicle.car', 'vehicle.truck']
    assert set(np.unique(out['gt_instance'][0])) == {0, 1, 2, 3}
    ped = run([[anns[3]]], present_idx=0, categories=['human.pedestrian.adult'])
    ped_cells = ped['gt_segmentation'][0] > 0
    assert ped_cells.sum() > 0 and out['gt_segmentation'][0][ped_cells].sum() == 0
    vis = out['gt_visibility'][0]
    assert set(np.unique(vis[out['gt_instance'][0] == 1])) == {1}
    assert np.all(vis[out['gt_instance'][0] == 0] == 255)

    out2 = run([anns], present_idx=0, min_visibility=2)
    assert out2['gt_instance_tokens'] == ['c4', 't2']
    seg1, seg2 = out['gt_segmentation'][0], out2['gt_segmentation'][0]
    car1 = run([[anns[0]]], present_idx=0)['gt_segmentation'][0]
    np.testing.assert_array_equal(seg1 - seg2, car1)  # exactly the visibility-1 car is removed
    with pytest.raises(ValueError, match='min_visibility'):
        GenerateBEVTargets(min_visibility=5)


def test_empty_window():
    out = run([[] for _ in range(6)])
    assert out['gt_segmentation'].sum() == 0 and out['gt_instance'].sum() == 0
    assert out['gt_centerness'].sum() == 0
    assert np.all(out['gt_flow'] == 255) and np.all(out['gt_offset'] == 255)
    assert out['gt_instance_tokens'] == [] and out['gt_ann_tokens'] == [[]] * 6


def test_nan_errors_name_the_token():
    bad = make_ann('badann', 'i0', [np.nan, 0, 0])
    with pytest.raises(ValueError, match='badann.*sample2'):
        run([[], [], [bad]])
    bad = make_ann('badsize', 'i0', [1, 0, 0], wlh=(1, np.inf, 1))
    with pytest.raises(ValueError, match='badsize.*size'):
        run([[bad]], present_idx=0)
    pose = np.eye(4)
    pose[1, 3] = np.nan
    poses = [np.eye(4)] * 3
    poses[1] = pose
    with pytest.raises(ValueError, match='ego2global of sample sample1'):
        run([[], [], []], ego2globals=poses)
    with pytest.raises(ValueError, match='present_ego2global of window sample1'):
        run([[], []], present=pose)


def test_bev_grid_resolution_rules():
    res = make_results([[]])
    with pytest.raises(KeyError, match='bev_grid'):
        GenerateBEVTargets().transform(dict(res))
    out = GenerateBEVTargets().transform(dict(res, bev_grid=SHORT))
    assert out['gt_instance'].shape == (1, *bev_grid_size(SHORT))
    with pytest.raises(ValueError, match='whole number'):
        GenerateBEVTargets().transform(
            dict(res, bev_grid=dict(xbound=(-50, 50, 0.3), ybound=(-50, 50, 0.5))))


def _scene(rng, n=15, span=35.0):
    return [make_ann(f'a{k}', f'i{k}', [*rng.uniform(-span, span, 2), 0.0],
                     wlh=(rng.uniform(1.7, 3.0), rng.uniform(4.0, 12.0), 2.0),
                     yaw=rng.uniform(-np.pi, np.pi)) for k in range(n)]


def test_bev_aug_direction():
    # A maps augmented-frame points to present-ego points; an object at p is drawn at A^-1 p.
    ann = make_ann('a0', 'i0', [20.0, 0.0, 0.0])
    aug = rigid_from_yaw([10.0, 0.0, 0.0], 0.0)
    seg = run([[ann]], present_idx=0, bev_aug=aug)['gt_segmentation'][0]
    np.testing.assert_allclose(centroid(seg), metric_to_cell([10.0, 0.0], LONG), atol=0.5)


def test_bev_aug_integer_shift_is_exact():
    rng = np.random.default_rng(3)
    frames = [_scene(rng, span=30.0)]
    dr, dc = 6, -4  # cells
    aug = rigid_from_yaw([dr * 0.5, dc * 0.5, 0.0], 0.0)  # x_aug = x - 3 m -> rows shift by +6
    base = run(frames, present_idx=0)
    moved = run(frames, present_idx=0, bev_aug=aug)
    h, w = bev_grid_size(LONG)
    src = (slice(0, h - dr), slice(-dc, w))
    dst = (slice(dr, h), slice(0, w + dc))
    for key in ('gt_segmentation', 'gt_instance', 'gt_centerness', 'gt_visibility'):
        a, b = base[key][0], moved[key][0]
        if key == 'gt_centerness':
            np.testing.assert_allclose(b[dst], a[src], atol=1e-6)
        else:
            np.testing.assert_array_equal(b[dst], a[src])
    for key in ('gt_offset', 'gt_flow'):
        np.testing.assert_array_equal(moved[key][0][(slice(None), ) + dst],
                                      base[key][0][(slice(None), ) + src])


@pytest.mark.parametrize('yaw, shift, min_iou', [(np.pi / 2, (3.0, -2.0), 0.95),
                                                 (np.deg2rad(12.0), (-5.0, 4.5), 0.85),
                                                 (np.deg2rad(-20.0), (20.0, -10.0), 0.85)])
def test_bev_aug_rotation_matches_resampling(yaw, shift, min_iou):
    rng = np.random.default_rng(4)
    frames = [[make_ann(f'a{k}', f'i{k}', [*rng.uniform(-30, 30, 2), 0.0],
                        wlh=(rng.uniform(2.5, 4.0), rng.uniform(8.0, 16.0), 3.0),
                        yaw=rng.uniform(-np.pi, np.pi)) for k in range(12)]]
    aug = rigid_from_yaw([*shift, 0.0], yaw)
    base = run(frames, present_idx=0)['gt_instance'][0]
    moved = run(frames, present_idx=0, bev_aug=aug)['gt_instance'][0]
    # Resample: the augmented cell sampling v shows what the present frame has at A v.
    v = bev_sample_points(LONG)
    p = v @ aug[:2, :2].T + aug[:2, 3]
    rc = np.round(metric_to_cell(p, LONG)).astype(int)
    h, w = bev_grid_size(LONG)
    ok = (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)
    resampled = np.zeros_like(base)
    resampled[ok] = base[rc[ok][:, 0], rc[ok][:, 1]]
    moved[~ok] = 0
    # Both sides carry about half a cell of rasterisation jitter on every edge: a nearest
    # resampling of the rotated masks reaches IoU ~0.89 for truck-sized boxes at 0.5 m (1.0 at
    # 90 deg).
    assert mask_iou(moved > 0, resampled > 0) > min_iou
    # No bias: object centroids agree within the corner rounding (<= 0.5 cell) ...
    diffs = [centroid(moved == k) - centroid(resampled == k)
             for k in np.unique(resampled[resampled > 0])
             if (moved == k).sum() > 20 and (resampled == k).sum() > 20]
    assert len(diffs) >= 5
    assert np.abs(diffs).max() < 0.75 and np.abs(np.mean(diffs, axis=0)).max() < 0.2
    # ... and every disagreement is a boundary cell (within one cell of the other mask).
    kernel = np.ones((3, 3), np.uint8)
    fg_m, fg_r = (moved > 0).astype(np.uint8), (resampled > 0).astype(np.uint8)
    assert not np.any(fg_m > cv2.dilate(fg_r, kernel))
    assert not np.any(fg_r > cv2.dilate(fg_m, kernel))


def test_yaw_only_ignores_pitch_and_roll():
    from pyquaternion import Quaternion
    q = Quaternion(axis=[0, 0, 1], angle=0.6) * Quaternion(axis=[0, 1, 0], angle=0.03) \
        * Quaternion(axis=[1, 0, 0], angle=-0.02)
    present = rigid_from_quaternion([400.0, 800.0, 2.0], q.elements)
    rng = np.random.default_rng(5)
    local = _scene(rng, n=20)
    anns = []
    for a in local:  # place the scene around the present ego
        a = dict(a)
        a['translation'] = (present @ np.append(a['translation'], 1.0))[:3]
        anns.append(a)
    frames = [anns] * 2
    full = run(frames, present=present)
    flat = run(frames, present=yaw_only(present))
    for key in ('gt_segmentation', 'gt_instance', 'gt_offset', 'gt_flow'):
        np.testing.assert_array_equal(full[key], flat[key])
    np.testing.assert_allclose(full['gt_centerness'], flat['gt_centerness'], atol=1e-6)
    six_dof = run(frames, present=present, yaw_only=False)['gt_segmentation']
    assert mask_iou(six_dof, full['gt_segmentation']) > 0.9


def _literal_reference(frames, present, grid, aug, sigma=3.0):
    """The authors' recipe, literally and slowly (docs/authors_model.md): per object, draw in
    the (x -> column, y -> row) image, offsets / centerness in that image, transpose + flip at the
    end, flow on the final maps with a loop per instance."""
    from pyquaternion import Quaternion
    (x_min, _, res_x), (y_min, _, res_y) = grid['xbound'], grid['ybound']
    h, w = bev_grid_size(grid)
    uu, vv = np.meshgrid(np.arange(h, dtype=float), np.arange(w, dtype=float))  # (W, H)
    to_bev = np.linalg.inv(aug) @ np.linalg.inv(yaw_only(present))
    ids, maps = {}, []
    for anns in frames:
        inst = np.zeros((w, h), np.int32)
        off = np.full((2, w, h), 255.0)
        heat = np.zeros((w, h))
        for ann in anns:
            if not ann['category'].startswith('vehicle.'):
                continue
            k = ids.setdefault(ann['instance_token'], len(ids) + 1)
            wid, length, hei = ann['size']
            rot = Quaternion(ann['rotation']).rotation_matrix
            local = np.array([[length / 2, -wid / 2, -hei / 2], [-length / 2, -wid / 2, -hei / 2],
                              [-length / 2, wid / 2, -hei / 2], [length / 2, wid / 2, -hei / 2]])
            pts = local @ rot.T + ann['translation']
            pts = (np.c_[pts, np.ones(4)] @ to_bev.T)[:, :2]
            img = (pts - [x_min, y_min]) / [res_x, res_y]
            cv2.fillConvexPoly(inst, np.round(img).astype(np.int32), k)
            cu, cv = img.mean(axis=0)
            du, dv = cu - uu, cv - vv
            m = inst == k
            off[0][m] = -np.round(du[m])
            off[1][m] = -np.round(dv[m])
            heat = np.maximum(heat, np.exp(-(du**2 + dv**2) / (2 * sigma**2)))
        flip = lambda a: np.swapaxes(a, -1, -2)[..., ::-1, ::-1]  # noqa: E731
        maps.append((flip(inst), flip(off), flip(heat)))
    inst = np.stack([m[0] for m in maps])
    flow = np.full((len(frames), 2, h, w), 255.0)
    for k in ids.values():
        for t in range(len(frames)):
            cur = np.argwhere(inst[t] == k)
            prev = np.argwhere(inst[max(t - 1, 0)] == k)
            if len(cur) == 0 or len(prev) == 0:
                continue
            c = np.round(prev.mean(axis=0))
            flow[t, 0, cur[:, 0], cur[:, 1]] = c[1] - cur[:, 1]
            flow[t, 1, cur[:, 0], cur[:, 1]] = c[0] - cur[:, 0]
    return inst, np.stack([m[1] for m in maps]), np.stack([m[2] for m in maps]), flow


@pytest.mark.parametrize('grid', [LONG, SHORT])
def test_matches_literal_recipe(grid):
    rng = np.random.default_rng(7)
    span = grid['xbound'][1]
    present = rigid_from_yaw([50.0, -20.0, 0.3], 2.1)
    n, frames = 25, []
    starts = rng.uniform(-1.1 * span, 1.1 * span, (n, 2))  # some off the grid / on the border
    vel = rng.uniform(-0.1, 0.1, (n, 2)) * span
    for t in range(6):
        anns = []
        for k in rng.permutation(n):  # annotation order changes between frames
            if rng.random() < 0.15:
                continue  # occasional gaps
            xy = starts[k] + vel[k] * t
            world = present @ np.array([xy[0], xy[1], 0.4, 1.0])
            anns.append(make_ann(f'a{k}_{t}', f'i{k}', world[:3],
                                 wlh=(rng.uniform(1.5, 3), rng.uniform(3.5, 10), 2.0),
                                 yaw=rng.uniform(-np.pi, np.pi)))
        frames.append(anns)
    aug = rigid_from_yaw([3.3, -1.7, 0.0], 0.25)
    out = GenerateBEVTargets().transform(
        dict(make_results(frames, present=present, bev_aug=aug), bev_grid=grid))
    inst, off, heat, flow = _literal_reference(frames, present, grid, aug)
    np.testing.assert_array_equal(out['gt_instance'], inst)
    np.testing.assert_array_equal(out['gt_offset'], off)
    np.testing.assert_array_equal(out['gt_flow'], flow)
    np.testing.assert_allclose(out['gt_centerness'], heat, atol=1e-6)
    assert out['gt_segmentation'].sum() > 100 and (flow != 255).any() and (flow == 255).any()
