"""``LoadMultiViewImages``: decode the T_in x N camera images of a window and stack their cameras.

Images are decoded with PIL (strict: a truncated file is an error, never a half-grey image). With
``decode_scale`` a JPEG is decoded directly at 1/2, 1/4 or 1/8 of its size by libjpeg's DCT scaling
("draft" mode), several times faster than a full decode followed by a resize. That reduction is a
centre-aligned resize (``x' = d (x + 0.5) - 0.5``, measured), recorded in ``img_aug_mat`` and folded
into ``cam2img``, so the intrinsics always describe the decoded pixels (pixel centres at integer
coordinates, see :mod:`tgrip.geometry.image_affine`).
"""
import os.path as osp

import cv2
import numpy as np
from mmcv.transforms import BaseTransform
from PIL import Image, ImageFile

from tgrip.structures.nuscenes_constants import CAM_ORDER
from tgrip.geometry.image_affine import resize_matrix
from tgrip.geometry.transforms import check_matrix
from tgrip.registry import TRANSFORMS

__all__ = ['LoadMultiViewImages', 'ImageLoadError', 'DEFAULT_CAM_ORDER']

DEFAULT_CAM_ORDER = CAM_ORDER  # the info files' order
_DECODE_FACTORS = {1.0: 1, 0.5: 2, 0.25: 4, 0.125: 8}  # libjpeg's DCT scaling supports these only


class ImageLoadError(OSError):
    """An image file exists but cannot be decoded (corrupt, truncated, unsupported)."""


def decode_image(path, factor=1):
    """Decode one image file to an RGB uint8 array, optionally reduced by an integer ``factor``.

    Module-level so tests can count decodes. A JPEG is reduced while decoding (draft mode); any
    other format is decoded in full and box-filtered, with the same centre-aligned geometry and the
    same output size ``ceil(size / factor)``.

    Args:
        path (str): image file.
        factor (int): 1, 2, 4 or 8.

    Returns:
        tuple: ``(img, (H, W))``: (h, w, 3) uint8 RGB, and the file's own size.

    Raises:
        OSError (incl. PIL's UnidentifiedImageError) / ValueError / SyntaxError from PIL on a broken
        file; the caller turns them into :class:`ImageLoadError`.
    """
    tolerant = ImageFile.LOAD_TRUNCATED_IMAGES
    # PIL's truncated-image tolerance is a process-wide switch another library may have turned
    # on; force the strict behaviour for our decode so a cut-off file raises.
    ImageFile.LOAD_TRUNCATED_IMAGES = False
    try:
        with Image.open(path) as im:
            w, h = im.size
            reduced = factor > 1 and im.format == 'JPEG' and im.draft(
                'RGB', (max(w // factor, 1), max(h // factor, 1))) is not None
            im.load()
            img = np.asarray(im if im.mode == 'RGB' else im.convert('RGB'))
    finally:
        ImageFile.LOAD_TRUNCATED_IMAGES = tolerant
    out_hw = (-(-h // factor), -(-w // factor))
    if factor > 1 and not reduced:
        img = _box_reduce(img, factor)
    if img.shape[:2] != out_hw:
        raise ValueError(f'decoded size {img.shape[:2]} != expected {out_hw} at 1/{factor}')
    return img, (h, w)


def _box_reduce(img, factor):
    """Average ``factor`` x ``factor`` blocks (edge-replicated to a multiple of ``factor``)."""
    h, w = img.shape[:2]
    ph, pw = -h % factor, -w % factor
    if ph or pw:
        img = np.pad(img, ((0, ph), (0, pw), (0, 0)), mode='edge')
    out = (img.shape[1] // factor, img.shape[0] // factor)
    return cv2.resize(img, out, interpolation=cv2.INTER_AREA)


@TRANSFORMS.register_module()
class LoadMultiViewImages(BaseTransform):
    """Load the images of every input frame and camera, with their calibration, as stacked arrays.

    Required Keys:

    - input_infos (list[dict]): T_in sample infos, oldest first; ``cams[CAM]`` holds ``img_path``
      (absolute), ``cam2img`` (3, 3), ``cam2ego`` (4, 4), ``ego2global`` (4, 4) and optionally
      ``width`` / ``height`` (checked against the file).
    - token (str, optional): the present sample token (error messages).
    - cam_order (list[str], optional): camera order when the transform has none of its own.

    Added Keys:

    - imgs (np.ndarray): (T_in, N, H, W, 3) uint8, RGB (BGR with ``to_rgb=False``).
    - cam2img (np.ndarray): (T_in, N, 3, 3) float64, intrinsics of the *decoded* pixels.
    - cam2ego (np.ndarray): (T_in, N, 4, 4) float64.
    - cam_ego2global (np.ndarray): (T_in, N, 4, 4) float64, each camera's own ego pose.
    - img_aug_mat (np.ndarray): (T_in, N, 3, 3) float64, original-file pixel -> current pixel
      (identity, or the decode reduction).
    - img_paths (list[list[str]]): (T_in, N).
    - cam_order (list[str]): the N camera names, in stacking order.
    - ori_shape (tuple[int, int]): (H, W) of the files.
    - img_shape (tuple[int, int]): (H, W) of ``imgs``.

    Args:
        cam_order (Sequence[str], optional): camera names in stacking order; default
            ``results['cam_order']`` if given, else :data:`DEFAULT_CAM_ORDER`.
        to_rgb (bool): RGB (True) or BGR channel order. Default True.
        decode_scale (float, optional): decode at 1/2, 1/4 or 1/8 of the file size (0.5, 0.25,
            0.125); ``None`` or 1 decodes in full.
    """

    def __init__(self, cam_order=None, to_rgb=True, decode_scale=None):
        self.cam_order = None if cam_order is None else list(cam_order)
        self.to_rgb = to_rgb
        scale = 1.0 if decode_scale is None else float(decode_scale)
        if scale not in _DECODE_FACTORS:
            raise ValueError(f'decode_scale must be one of {sorted(_DECODE_FACTORS)} or None, '
                             f'got {decode_scale}')
        self.decode_scale = scale
        self.factor = _DECODE_FACTORS[scale]

    def _load_one(self, path, token):
        if not osp.isfile(path):
            raise FileNotFoundError(f'image file not found: {path} (sample {token})')
        try:
            return decode_image(path, self.factor)
        except (OSError, ValueError, SyntaxError) as err:
            msg = f'cannot decode image {path} (sample {token}): {type(err).__name__}: {err}'
            raise ImageLoadError(msg) from err

    def transform(self, results):
        infos = results['input_infos']
        cam_order = self.cam_order or list(results.get('cam_order') or DEFAULT_CAM_ORDER)
        present = results.get('token', '?')
        n_t, n_c = len(infos), len(cam_order)
        if n_t == 0 or n_c == 0:
            raise ValueError(f'sample {present}: no input frames or no cameras to load')
        imgs = None
        ori_hw = None
        cam2img = np.empty((n_t, n_c, 3, 3))
        cam2ego = np.empty((n_t, n_c, 4, 4))
        ego2global = np.empty((n_t, n_c, 4, 4))
        paths = []
        for t, info in enumerate(infos):
            token = info.get('token', present)
            paths.append([])
            for n, cam in enumerate(cam_order):
                try:
                    cam_info = info['cams'][cam]
                except KeyError:
                    raise KeyError(f'camera {cam} missing from sample {token}') from None
                what = f'of camera {cam} in sample {token}'
                cam2img[t, n] = check_matrix(cam_info['cam2img'], f'cam2img {what}', (3, 3))
                cam2ego[t, n] = check_matrix(cam_info['cam2ego'], f'cam2ego {what}', (4, 4))
                ego2global[t, n] = check_matrix(cam_info['ego2global'], f'ego2global {what}',
                                                (4, 4))
                path = cam_info['img_path']
                img, file_hw = self._load_one(path, token)
                info_hw = (cam_info.get('height'), cam_info.get('width'))
                if None not in info_hw and tuple(info_hw) != file_hw:
                    raise ValueError(f'image {path} (sample {token}) is {file_hw[1]}x{file_hw[0]} '
                                     f'but the info records {info_hw[1]}x{info_hw[0]}')
                if imgs is None:
                    ori_hw = file_hw
                    imgs = np.empty((n_t, n_c) + img.shape, dtype=np.uint8)
                elif file_hw != ori_hw:
                    raise ValueError(
                        f'images of one window differ in size: {path} (sample {token}) is '
                        f'{file_hw[1]}x{file_hw[0]}, {paths[0][0]} is {ori_hw[1]}x{ori_hw[0]}')
                imgs[t, n] = img if self.to_rgb else img[..., ::-1]
                paths[t].append(path)
        dec = resize_matrix(1.0 / self.factor)
        results['imgs'] = imgs
        results['cam2img'] = dec @ cam2img  # broadcast over (T_in, N)
        results['cam2ego'] = cam2ego
        results['cam_ego2global'] = ego2global
        results['img_aug_mat'] = np.broadcast_to(dec, (n_t, n_c, 3, 3)).copy()
        results['img_paths'] = paths
        results['cam_order'] = cam_order
        results['ori_shape'] = tuple(ori_hw)
        results['img_shape'] = tuple(imgs.shape[2:4])
        return results

    def __repr__(self):
        return (f'{self.__class__.__name__}(cam_order={self.cam_order}, to_rgb={self.to_rgb}, '
                f'decode_scale={self.decode_scale})')
