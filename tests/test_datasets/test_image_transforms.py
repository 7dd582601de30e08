"""LoadMultiViewImages + MultiViewImageAug: geometry round trip, determinism, errors, decode count.

The round trip: a marker is drawn where a known 3D ego-frame point projects with the original
intrinsics; after loading and augmenting, the point projected with the *augmented* ``cam2img`` must
land on the marker's centroid in the augmented image (within 1 px). A realistic camera: the nuScenes
front intrinsics (fx = fy = 1266, cx = 816, cy = 491 at 1600x900) scaled to 400x225, and the front
camera's extrinsics, yawed for the other five cameras.
"""
import math

import cv2
import numpy as np
import pytest
from PIL import Image, ImageFile

from tgrip.datasets.transforms import load_multi_view_images as lmvi
from tgrip.datasets.transforms.load_multi_view_images import (DEFAULT_CAM_ORDER, ImageLoadError,
                                                              LoadMultiViewImages)
from tgrip.datasets.transforms.multi_view_image_aug import MultiViewImageAug
from tgrip.geometry.image_affine import (compose_image_aug, resize_matrix, rotate_about,
                                         transform_pixels)
from tgrip.registry import TRANSFORMS

T_IN = 3
CAMS = list(DEFAULT_CAM_ORDER)
SRC_H, SRC_W = 225, 400
FINAL = (112, 200)  # the paper's 448x800 from 1600x900, at 1/4 size
TOL_PX = 0.5  # the brief asks for 1 px; the measured residual of a 3x3 marker is about 0.15 px
K_SRC = np.diag([0.25, 0.25, 1.0]) @ np.array([[1266., 0., 816.], [0., 1266., 491.], [0, 0, 1]])
FRONT_Q = (0.4998, -0.5030, 0.4998, -0.4974)  # (w, x, y, z), nuScenes CAM_FRONT
FRONT_T = (1.70, 0.016, 1.51)
CAM_YAW = dict(CAM_FRONT_LEFT=55., CAM_FRONT=0., CAM_FRONT_RIGHT=-55., CAM_BACK_LEFT=110.,
               CAM_BACK=180., CAM_BACK_RIGHT=-110.)


def quat_rot(q):
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def cam2ego_of(cam):
    a = math.radians(CAM_YAW[cam])
    yaw = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    mat = np.eye(4)
    mat[:3, :3] = yaw @ quat_rot(FRONT_Q)
    mat[:3, 3] = yaw @ np.array(FRONT_T)
    return mat


def project(cam2img, cam2ego, pt_ego):
    """Devkit-style projection p = K X / z of an ego-frame point; returns (x, y) pixels."""
    p_cam = (np.linalg.inv(cam2ego) @ np.append(pt_ego, 1.0))[:3]
    assert p_cam[2] > 0
    p = cam2img @ p_cam
    return p[:2] / p[2]


def centroid(img, thr=0.0):
    w = np.clip(img.astype(np.float64).mean(-1) - thr, 0, None)
    assert w.sum() > 0, 'marker left the image'
    ys, xs = np.mgrid[:img.shape[0], :img.shape[1]]
    return np.array([(w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()])


def write_image(path, img, quality=95):
    Image.fromarray(img).save(str(path), quality=quality)


class Window:
    """A synthetic T_in x 6 window on disk: one 3x3 white marker per image, at a known 3D point."""

    def __init__(self, root, ext='.png', size=(SRC_H, SRC_W), seed=0, marker_px=None):
        rng = np.random.default_rng(seed)
        h, w = size
        kmat = np.diag([w / SRC_W, h / SRC_H, 1.0]) @ K_SRC
        self.points, self.infos = {}, []
        for t in range(T_IN):
            token = f'token_t{t}'
            cams = {}
            for n, cam in enumerate(CAMS):
                px, py = marker_px or (int(rng.integers(0.15 * w, 0.85 * w)),
                                       int(rng.integers(0.25 * h, 0.75 * h)))
                img = np.zeros((h, w, 3), np.uint8)
                img[py - 1:py + 2, px - 1:px + 2] = 255
                path = root / f'{token}_{cam}{ext}'
                write_image(path, img)
                c2e = cam2ego_of(cam)
                depth = 5.0 + 3 * n + t
                p_cam = depth * np.linalg.solve(kmat, np.array([px, py, 1.0]))
                self.points[t, n] = (c2e @ np.append(p_cam, 1.0))[:3]
                cams[cam] = dict(img_path=str(path), cam2img=kmat.copy(), cam2ego=c2e,
                                 ego2global=np.eye(4), width=w, height=h,
                                 sample_data_token=f'sd_{t}_{n}', timestamp=t)
            self.infos.append(dict(token=token, cams=cams, ego2global=np.eye(4)))
        self.kmat = kmat

    def results(self):
        return dict(input_infos=self.infos, token=self.infos[-1]['token'], cam_order=list(CAMS))

    def path(self, t, n):
        return self.infos[t]['cams'][CAMS[n]]['img_path']


def run_pipeline(window, seed=0, decode_scale=None, **aug_kw):
    aug_kw.setdefault('final_size', FINAL)
    np.random.seed(seed)
    res = LoadMultiViewImages(decode_scale=decode_scale)(window.results())
    return MultiViewImageAug(**aug_kw)(res)


def max_marker_error(window, res, thr=0.0):
    errs = []
    for t in range(T_IN):
        for n in range(len(CAMS)):
            p = project(res['cam2img'][t, n], res['cam2ego'][t, n], window.points[t, n])
            errs.append(np.abs(p - centroid(res['imgs'][t, n], thr)).max())
    return max(errs)


# ---------------------------------------------------------------------------------- pure affines


def test_val_affine_nuscenes():
    # 1600x900 -> 800x450, 2 top rows dropped; centre-aligned resize: x' = 0.5 (x + 0.5) - 0.5.
    mat = compose_image_aug((900, 1600), (448, 800), 0.5)
    np.testing.assert_allclose(mat, [[0.5, 0, -0.25], [0, 0.5, -2.25], [0, 0, 1]], atol=1e-12)
    # The image corners map onto the output corners (edge coordinates).
    np.testing.assert_allclose(transform_pixels(mat, [[-0.5, 3.5], [1599.5, 899.5]]),
                               [[-0.5, -0.5], [799.5, 447.5]], atol=1e-12)


def test_resize_composes_and_rotation_matches_cv2():
    np.testing.assert_allclose(resize_matrix(0.497 / 0.5) @ resize_matrix(0.5),
                               resize_matrix(0.497), atol=1e-12)
    for angle in (-2.5, 1.0, 30.0):
        np.testing.assert_allclose(rotate_about(angle, (99.5, 55.5))[:2],
                                   cv2.getRotationMatrix2D((99.5, 55.5), angle, 1.0), atol=1e-12)


def test_registered():
    assert TRANSFORMS.get('LoadMultiViewImages') is LoadMultiViewImages
    assert TRANSFORMS.get('MultiViewImageAug') is MultiViewImageAug


# ---------------------------------------------------------------------------------- round trip


@pytest.mark.parametrize('seed,kw', [
    (0, {}), (1, {}), (2, {}),
    (3, dict(rotate=2.5)), (4, dict(rotate=-2.5)),
    (5, dict(zoom=0.95)), (6, dict(zoom=1.05)),
    (7, dict(resize_scale=0.505, crop_top=0.05, zoom=1.05, rotate=2.5)),
    (8, dict(resize_scale=0.495, crop_top=0.0, zoom=0.95, rotate=-2.5)),
])
def test_round_trip_train(tmp_path, seed, kw):
    window = Window(tmp_path, seed=seed)
    res = run_pipeline(window, seed=seed, **kw)
    assert res['imgs'].shape == (T_IN, len(CAMS)) + FINAL + (3, )
    assert res['imgs'].dtype == np.uint8 and res['img_shape'] == FINAL
    assert max_marker_error(window, res) < TOL_PX
    # img_aug_mat maps original-file pixels to output pixels: K_out = img_aug_mat @ K_file.
    np.testing.assert_allclose(res['cam2img'], res['img_aug_mat'] @ window.kmat, atol=1e-9)


def test_round_trip_val(tmp_path):
    window = Window(tmp_path, seed=11)
    res = run_pipeline(window, is_train=False)
    assert max_marker_error(window, res) < TOL_PX
    # 400x225 -> 200x112.5 -> bottom-aligned 112 rows: 0.5 row dropped at the top.
    np.testing.assert_allclose(res['img_aug_mat'][0, 0], compose_image_aug(
        (SRC_H, SRC_W), FINAL, 0.5, None), atol=1e-12)
    np.testing.assert_allclose(res['img_aug_mat'][0, 0][1], [0, 0.5, -0.75], atol=1e-12)


@pytest.mark.parametrize('ext', ['.jpg', '.png'])  # libjpeg draft decode / box-filter fallback
@pytest.mark.parametrize('is_train', [True, False])
def test_round_trip_decode_scale(tmp_path, ext, is_train):
    window = Window(tmp_path, ext=ext, seed=21)
    res = run_pipeline(window, seed=5, decode_scale=0.5, is_train=is_train, rotate=(-2.5, 2.5))
    assert max_marker_error(window, res, thr=20.0 if ext == '.jpg' else 0.0) < TOL_PX
    # Same draws with a full decode give the same file->output affine (resizes compose exactly).
    ref = run_pipeline(window, seed=5, is_train=is_train, rotate=(-2.5, 2.5))
    np.testing.assert_allclose(res['img_aug_mat'], ref['img_aug_mat'], atol=1e-9)
    np.testing.assert_allclose(res['cam2img'], ref['cam2img'], atol=1e-9)


def test_decode_scale_loader_outputs(tmp_path):
    window = Window(tmp_path, ext='.jpg', seed=3)
    res = LoadMultiViewImages(decode_scale=0.5)(window.results())
    # 225 rows at 1/2 -> ceil(112.5) = 113, as libjpeg does.
    assert res['imgs'].shape == (T_IN, len(CAMS), 113, 200, 3)
    assert res['ori_shape'] == (SRC_H, SRC_W) and res['img_shape'] == (113, 200)
    np.testing.assert_allclose(res['img_aug_mat'][1, 2], resize_matrix(0.5))
    np.testing.assert_allclose(res['cam2img'][1, 2], resize_matrix(0.5) @ window.kmat)
    with pytest.raises(ValueError, match='decode_scale'):
        LoadMultiViewImages(decode_scale=0.3)


def test_off_diagonal_terms_and_diagonal_bug_fails(tmp_path):
    # Marker far from the pixel origin, rotation at its extreme: the rotation's off-diagonal terms
    # (times the pixel coordinates) move the projection by several pixels there.
    window = Window(tmp_path, marker_px=(360, 190))
    res = run_pipeline(window, seed=0, rotate=2.5)
    assert max_marker_error(window, res) < TOL_PX
    assert np.all(np.abs(res['cam2img'][..., 0, 1]) > 1.0)
    assert np.all(np.abs(res['cam2img'][..., 1, 0]) > 1e-3)
    # The authors' style update: rescale/shift fx, cx, fy, cy by the affine's diagonal only.
    errs = []
    for t in range(T_IN):
        for n in range(len(CAMS)):
            aff = res['img_aug_mat'][t, n]
            diag_only = np.array([[aff[0, 0], 0, aff[0, 2]], [0, aff[1, 1], aff[1, 2]], [0, 0, 1]])
            p = project(diag_only @ window.kmat, res['cam2ego'][t, n], window.points[t, n])
            errs.append(np.abs(p - centroid(res['imgs'][t, n])).max())
    assert min(errs) > 2.0


# ---------------------------------------------------------------------------------- determinism


def test_val_deterministic_and_train_draws_differ(tmp_path):
    window = Window(tmp_path, seed=4)
    a = run_pipeline(window, seed=0, is_train=False)
    b = run_pipeline(window, seed=1, is_train=False)
    np.testing.assert_array_equal(a['imgs'], b['imgs'])
    np.testing.assert_array_equal(a['cam2img'], b['cam2img'])
    assert a['imgs'].shape[2:4] == FINAL

    t1 = run_pipeline(window, seed=7)
    t2 = run_pipeline(window, seed=7)
    np.testing.assert_array_equal(t1['imgs'], t2['imgs'])  # seeded by numpy's global RNG
    for key in ('scale', 'crop_top', 'zoom', 'rotate'):
        draws = t1['img_aug_params'][key]
        assert draws.shape == (T_IN, len(CAMS))
        assert len(np.unique(draws)) == draws.size  # one draw per image
    t3 = run_pipeline(window, seed=8)
    assert not np.allclose(t1['img_aug_mat'], t3['img_aug_mat'])
    # Ranges are respected.
    p = t1['img_aug_params']
    assert 0.495 <= p['scale'].min() and p['scale'].max() <= 0.505
    assert np.abs(p['rotate']).max() <= 2.5 and 0.95 <= p['zoom'].min() <= p['zoom'].max() <= 1.05


def test_paper_size_val_shape():
    imgs = np.zeros((1, 2, 900, 1600, 3), np.uint8)
    cam2img = np.broadcast_to(np.eye(3), (1, 2, 3, 3))
    res = MultiViewImageAug(is_train=False)(dict(imgs=imgs, cam2img=cam2img))
    assert res['imgs'].shape == (1, 2, 448, 800, 3)
    np.testing.assert_allclose(res['img_aug_mat'][0, 1][:2], [[0.5, 0, -0.25], [0, 0.5, -2.25]])


# ---------------------------------------------------------------------------------- loader


def test_loader_outputs_and_order(tmp_path):
    window = Window(tmp_path, seed=9)
    res = LoadMultiViewImages()(window.results())
    assert res['imgs'].shape == (T_IN, 6, SRC_H, SRC_W, 3) and res['imgs'].dtype == np.uint8
    assert res['cam2img'].shape == (T_IN, 6, 3, 3) and res['cam2img'].dtype == np.float64
    assert res['cam2ego'].shape == res['cam_ego2global'].shape == (T_IN, 6, 4, 4)
    np.testing.assert_array_equal(res['img_aug_mat'], np.broadcast_to(np.eye(3), (T_IN, 6, 3, 3)))
    assert res['ori_shape'] == res['img_shape'] == (SRC_H, SRC_W)
    assert res['img_paths'][2][4] == window.path(2, 4)
    np.testing.assert_allclose(res['cam2ego'][1, 3], cam2ego_of(CAMS[3]))

    order = ['CAM_BACK', 'CAM_FRONT']
    res2 = LoadMultiViewImages(cam_order=order, to_rgb=False)(window.results())
    assert res2['cam_order'] == order and res2['imgs'].shape[1] == 2
    np.testing.assert_array_equal(res2['imgs'][0, 1], res['imgs'][0, 1][..., ::-1])


def test_each_image_decoded_once(tmp_path, monkeypatch):
    window = Window(tmp_path, ext='.jpg', seed=1)
    opened, decoded = [], []
    real_open, real_decode = Image.open, lmvi.decode_image

    def counting_open(fp, *args, **kwargs):
        opened.append(fp)
        return real_open(fp, *args, **kwargs)

    def counting_decode(path, factor=1):
        decoded.append(path)
        return real_decode(path, factor)

    monkeypatch.setattr(Image, 'open', counting_open)
    monkeypatch.setattr(lmvi, 'decode_image', counting_decode)
    res = LoadMultiViewImages(decode_scale=0.5)(window.results())
    MultiViewImageAug(final_size=FINAL)(res)
    paths = [window.path(t, n) for t in range(T_IN) for n in range(6)]
    assert sorted(decoded) == sorted(paths)
    assert sorted(map(str, opened)) == sorted(paths)


# ---------------------------------------------------------------------------------- bad input


def test_missing_image_names_path_and_token(tmp_path):
    window = Window(tmp_path)
    path = window.path(1, 2)
    (tmp_path / path.rsplit('/', 1)[-1]).unlink()
    with pytest.raises(FileNotFoundError) as err:
        LoadMultiViewImages()(window.results())
    assert path in str(err.value) and 'token_t1' in str(err.value)


@pytest.mark.parametrize('decode_scale', [None, 0.5])
@pytest.mark.parametrize('damage', ['random_bytes', 'truncated', 'empty'])
def test_corrupt_image_names_path_and_token(tmp_path, monkeypatch, damage, decode_scale):
    window = Window(tmp_path, ext='.jpg')
    path = window.path(0, 5)
    rng = np.random.default_rng(0)
    write_image(path, rng.integers(0, 255, (SRC_H, SRC_W, 3), dtype=np.uint8))  # a large JPEG
    data = open(path, 'rb').read()
    bad = dict(random_bytes=rng.bytes(4000), truncated=data[:len(data) // 2], empty=b'')[damage]
    with open(path, 'wb') as f:
        f.write(bad)
    # Even with PIL's global "tolerate truncation" switch on, a cut-off file must raise.
    monkeypatch.setattr(ImageFile, 'LOAD_TRUNCATED_IMAGES', True)
    with pytest.raises(ImageLoadError) as err:
        LoadMultiViewImages(decode_scale=decode_scale)(window.results())
    assert isinstance(err.value, OSError)
    assert path in str(err.value) and 'token_t0' in str(err.value)
    assert ImageFile.LOAD_TRUNCATED_IMAGES is True  # the switch is restored


@pytest.mark.parametrize('key,shape', [('cam2img', (3, 3)), ('cam2ego', (4, 4)),
                                       ('ego2global', (4, 4))])
@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_non_finite_calibration(tmp_path, key, shape, bad):
    window = Window(tmp_path)
    mat = np.eye(shape[0])
    mat[0, -1] = bad
    window.infos[2]['cams']['CAM_BACK_LEFT'][key] = mat
    with pytest.raises(ValueError) as err:
        LoadMultiViewImages()(window.results())
    msg = str(err.value)
    assert key in msg and 'token_t2' in msg and 'CAM_BACK_LEFT' in msg


def test_size_mismatches(tmp_path):
    window = Window(tmp_path)
    path = window.path(2, 0)
    write_image(path, np.zeros((SRC_H // 2, SRC_W // 2, 3), np.uint8))
    with pytest.raises(ValueError, match='info records'):
        LoadMultiViewImages()(window.results())
    for info in window.infos:  # without recorded sizes: the window itself is inconsistent
        for cam in info['cams'].values():
            cam.pop('width')
            cam.pop('height')
    with pytest.raises(ValueError, match='differ in size') as err:
        LoadMultiViewImages()(window.results())
    assert path in str(err.value) and 'token_t2' in str(err.value)


def test_missing_camera(tmp_path):
    window = Window(tmp_path)
    del window.infos[0]['cams']['CAM_FRONT']
    with pytest.raises(KeyError, match='CAM_FRONT.*token_t0'):
        LoadMultiViewImages()(window.results())


def test_authors_style_reproduces_their_validation_images():
    """style='authors': their affine (x' = 0.5 x, y' = 0.5103 y - 11.23 at 1600x900 -> 448x800),
    sampled by PIL NEAREST at inv(A) of each output pixel centre, intrinsics A @ K."""
    h, w = 900, 1600
    rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing='ij')
    # every pixel encodes its own (row, col): 3 channels of base-256 digits
    code = rows * w + cols
    img = np.stack([code // 65536, (code // 256) % 256, code % 256], -1).astype(np.uint8)
    k = np.array([[1266., 0., 816.], [0., 1266., 491.], [0., 0., 1.]])
    res = MultiViewImageAug(final_size=(448, 800), resize_scale=(0.495, 0.505),
                            crop_top=(0.0, 0.05), is_train=False, interpolation='nearest',
                            style='authors')(dict(imgs=img[None, None], cam2img=k[None, None]))
    a = res['img_aug_mat'][0, 0]
    np.testing.assert_allclose(a[0], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(a[1], [0.0, 0.5 * 448 / 439, (448 - 461 * 448 / 439) / 2],
                               atol=1e-12)
    assert abs(a[1, 1] - 0.5103) < 1e-4 and abs(a[1, 2] + 11.23) < 1e-2
    np.testing.assert_allclose(res['cam2img'][0, 0], a @ k, atol=1e-9)
    out = res['imgs'][0, 0].astype(np.int64)
    got = out[..., 0] * 65536 + out[..., 1] * 256 + out[..., 2]
    # output pixel (r, c) shows file pixel floor(inv(A) (c + 0.5, r + 0.5))
    r_out, c_out = np.meshgrid(np.arange(448), np.arange(800), indexing='ij')
    src = np.linalg.inv(a) @ np.stack([c_out + 0.5, r_out + 0.5, np.ones_like(c_out)]).reshape(3, -1)
    src_c, src_r = np.floor(src[0]).astype(int), np.floor(src[1]).astype(int)
    inside = (src_r >= 0) & (src_r < h)
    assert inside.mean() > 0.99  # the stretch reaches the bottom edge
    expect = (src_r * w + src_c).reshape(448, 800)
    match = (got == expect) | ~inside.reshape(448, 800)
    assert match.mean() > 0.999, match.mean()  # PIL rounds a few exact half-way cases its way
    assert got[0].min() >= 22 * w  # the top 22 rows of the file are gone
    # the default style keeps the geometry centred (2 rows dropped, no stretch)
    dflt = MultiViewImageAug(final_size=(448, 800), is_train=False)(
        dict(imgs=img[None, None], cam2img=k[None, None]))
    assert abs(dflt['img_aug_mat'][0, 0][1, 1] - 0.5) < 1e-12
