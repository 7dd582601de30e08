"""``MultiViewImageAug``: per-image resize, sky crop, zoom and rotation, folded into the intrinsics.

Every image of the window (T_in x N) gets its own draw. All steps form one 3x3 affine ``A``
(:func:`tgrip.geometry.image_affine.compose_image_aug`), the image is warped once with
``cv2.warpAffine`` (outside pixels black) and the intrinsics are updated as the full product
``cam2img = A @ cam2img``. Unlike the authors' code, which rescales the intrinsics per diagonal
entry, this keeps the off-diagonal terms a rotation introduces, so a 3D point projected with the new
``cam2img`` lands on the same image content. Pixel centres are at integer coordinates (the
convention of ``cv2.warpAffine`` and of ``p = K X / z``).
"""
import cv2
import numpy as np
from mmcv.transforms import BaseTransform
from PIL import Image

from tgrip.geometry.image_affine import authors_image_aug, check_affine, compose_image_aug
from tgrip.registry import TRANSFORMS

__all__ = ['MultiViewImageAug']

_INTERPOLATIONS = {
    'nearest': cv2.INTER_NEAREST,
    'bilinear': cv2.INTER_LINEAR,
    'bicubic': cv2.INTER_CUBIC,
    'lanczos': cv2.INTER_LANCZOS4,
}
_PIL_FILTERS = {
    'nearest': Image.Resampling.NEAREST,
    'bilinear': Image.Resampling.BILINEAR,
    'bicubic': Image.Resampling.BICUBIC,
    'lanczos': Image.Resampling.LANCZOS,
}


def _as_range(value, name):
    """A number means fixed; a pair ``(lo, hi)`` means uniform in ``[lo, hi]``."""
    if np.isscalar(value):
        return float(value), float(value)
    lo, hi = (float(v) for v in value)
    if lo > hi:
        raise ValueError(f'{name} range must be (low, high) with low <= high, got {value}')
    return lo, hi


@TRANSFORMS.register_module()
class MultiViewImageAug(BaseTransform):
    """Resize / crop / zoom / rotate each camera image and fold the affine into ``cam2img``.

    Per image, in order: resize by ``s`` relative to the *original file* size ``ori_shape`` (any
    decode reduction already recorded in ``img_aug_mat`` is accounted for); cut a ``final_size``
    window, horizontally centred, whose top edge is ``c * resized_H`` rows below the top (sky crop;
    window parts outside the image turn black); magnify by ``z`` and rotate by ``r`` degrees
    (counter-clockwise on screen) about the output-image centre.

    Training (``is_train=True``): ``s, c, z, r`` are drawn independently for every one of the
    T_in x N images, uniformly from their ranges, with numpy's global RNG (so mmengine's seeding
    controls them). Validation (``is_train=False``): deterministic, ``s`` = the midpoint of
    ``resize_scale``, the window bottom-aligned (exactly ``resized_H - final_H`` rows dropped at the
    top; 1600x900 -> 800x450 -> 2 top rows dropped -> 448x800), ``z = 1``, ``r = 0``.

    Required Keys:

    - imgs (np.ndarray): (T_in, N, H, W, 3) uint8.
    - cam2img (np.ndarray): (T_in, N, 3, 3), intrinsics of ``imgs``.
    - ori_shape (tuple[int, int], optional): (H, W) of the original files; default ``imgs``'s.
    - img_aug_mat (np.ndarray, optional): (T_in, N, 3, 3) original-file pixel -> ``imgs`` pixel;
      default identity.

    Modified Keys:

    - imgs: (T_in, N, final_H, final_W, 3) uint8.
    - cam2img: ``A @ cam2img``.
    - img_aug_mat: original-file pixel -> output pixel.
    - img_shape: ``final_size``.

    Added Keys:

    - img_aug_params (dict[str, np.ndarray]): the (T_in, N) draws ``scale``, ``crop_top``
      (fraction actually dropped), ``zoom``, ``rotate`` (degrees).

    Args:
        final_size (tuple[int, int]): output (H, W). Default (448, 800).
        resize_scale (float | tuple[float, float]): resize factor relative to the original file.
            Default (0.495, 0.505).
        crop_top (float | tuple[float, float]): fraction of the resized height dropped at the top
            (training only). Default (0.0, 0.05).
        zoom (float | tuple[float, float]): magnification about the output centre (training only).
            Default (0.95, 1.05).
        rotate (float | tuple[float, float]): degrees about the output centre (training only).
            Default (-2.5, 2.5).
        is_train (bool): random draws (True) or the deterministic validation affine (False).
        interpolation (str): 'nearest', 'bilinear', 'bicubic' or 'lanczos'. Default 'bilinear'.
        style (str): ``'default'`` (the geometry above) or ``'authors'``: the images the
            authors' released checkpoints were trained and evaluated on, for
            ``configs/official/``: their affine (:func:`tgrip.geometry.image_affine.
            authors_image_aug`: at validation 22 top rows of the file dropped and the height
            stretched by ~2 %; in training their integer-truncated crop and zoom boxes, with
            ``crop_top`` read as their kept fraction ``1 - crop_top``), warped with PIL's
            ``Image.transform`` (use ``interpolation='nearest'``, PIL's and their default filter,
            and decode the full-size file). The intrinsics follow as ``A @ K`` either way.
    """

    def __init__(self,
                 final_size=(448, 800),
                 resize_scale=(0.495, 0.505),
                 crop_top=(0.0, 0.05),
                 zoom=(0.95, 1.05),
                 rotate=(-2.5, 2.5),
                 is_train=True,
                 interpolation='bilinear',
                 style='default'):
        if style not in ('default', 'authors'):
            raise ValueError(f"style must be 'default' or 'authors', got {style!r}")
        self.style = style
        self.final_size = tuple(int(v) for v in final_size)
        if len(self.final_size) != 2 or min(self.final_size) <= 0:
            raise ValueError(f'final_size must be a positive (H, W), got {final_size}')
        self.resize_scale = _as_range(resize_scale, 'resize_scale')
        self.crop_top = _as_range(crop_top, 'crop_top')
        self.zoom = _as_range(zoom, 'zoom')
        self.rotate = _as_range(rotate, 'rotate')
        if self.resize_scale[0] <= 0 or self.zoom[0] <= 0:
            raise ValueError('resize_scale and zoom must be positive')
        if not 0.0 <= self.crop_top[0] <= self.crop_top[1] < 1.0:
            raise ValueError(f'crop_top must lie in [0, 1), got {crop_top}')
        if interpolation not in _INTERPOLATIONS:
            raise ValueError(f'interpolation must be one of {sorted(_INTERPOLATIONS)}, '
                             f'got {interpolation!r}')
        self.is_train = is_train
        self.interpolation = interpolation

    def _draw(self, shape):
        """(T_in, N) arrays of scale, crop-top fraction (None = bottom aligned), zoom, rotation."""
        if not self.is_train:
            scale = np.full(shape, sum(self.resize_scale) / 2.0)
            if self.style == 'authors':
                scale = np.full(shape, float(np.mean(self.resize_scale)))
            return scale, None, np.ones(shape), np.zeros(shape)
        return tuple(np.random.uniform(lo, hi, size=shape)
                     for lo, hi in (self.resize_scale, self.crop_top, self.zoom, self.rotate))

    def _authors_affine(self, ori_hw, scale, crop, zoom, rot):
        """Their per-image affine and the fraction of the resized height they crop."""
        new_w, new_h = int(ori_hw[1] * scale), int(ori_hw[0] * scale)
        if self.is_train:
            keep = 1.0 - crop  # their crop_up_pct draw
            zoom_f = zoom
        else:  # their validation: the means of the ranges, no zoom, no rotation
            keep = float(np.mean([1.0 - self.crop_top[1], 1.0 - self.crop_top[0]]))
            zoom_f, rot = 1.0, 0.0
        crop_h = int((1 - keep) * new_h)
        zh, zw = ((new_h - crop_h) * (1 - zoom_f)) // 2, (new_w * (1 - zoom_f)) // 2
        box = (-zw, -zh, zw + new_w, zh + new_h - crop_h)
        return authors_image_aug(ori_hw, self.final_size, scale, crop_h, box, rot), \
            crop_h / new_h

    def transform(self, results):
        imgs = results['imgs']
        if imgs.ndim != 5 or imgs.shape[-1] != 3:
            raise ValueError(f'imgs must be (T_in, N, H, W, 3), got {imgs.shape}')
        n_t, n_c = imgs.shape[:2]
        ori_hw = tuple(results.get('ori_shape', imgs.shape[2:4]))
        prev = results.get('img_aug_mat')
        if prev is None:
            prev = np.broadcast_to(np.eye(3), (n_t, n_c, 3, 3))
        cam2img = np.asarray(results['cam2img'], dtype=np.float64)
        out_h, out_w = self.final_size
        scale, crop, zoom, rot = self._draw((n_t, n_c))
        crop_used = np.empty((n_t, n_c))
        out_imgs = np.empty((n_t, n_c, out_h, out_w, 3), dtype=np.uint8)
        new_cam2img = np.empty_like(cam2img)
        aug_mat = np.empty((n_t, n_c, 3, 3))
        flags = _INTERPOLATIONS[self.interpolation]
        for t in range(n_t):
            for n in range(n_c):
                if self.style == 'authors':
                    total, crop_used[t, n] = self._authors_affine(
                        ori_hw, scale[t, n], None if crop is None else crop[t, n], zoom[t, n],
                        rot[t, n])
                else:
                    res_h = ori_hw[0] * scale[t, n]
                    c = (res_h - out_h) / res_h if crop is None else crop[t, n]
                    crop_used[t, n] = c
                    total = compose_image_aug(ori_hw, self.final_size, scale[t, n], c,
                                              zoom[t, n], rot[t, n])
                # The warp starts from the current pixels, not the file's: undo what came before.
                mat = total @ np.linalg.inv(check_affine(prev[t, n], 'img_aug_mat'))
                if self.style == 'authors':
                    # PIL samples the input at inv(A) of each output pixel, as their loader does
                    inv = np.linalg.inv(mat)
                    out_imgs[t, n] = np.asarray(Image.fromarray(imgs[t, n]).transform(
                        (out_w, out_h), Image.Transform.AFFINE, data=tuple(inv[:2].ravel()),
                        resample=_PIL_FILTERS[self.interpolation]))
                else:
                    out_imgs[t, n] = cv2.warpAffine(
                        imgs[t, n], mat[:2], (out_w, out_h), flags=flags,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                new_cam2img[t, n] = mat @ cam2img[t, n]
                aug_mat[t, n] = total
        results['imgs'] = out_imgs
        results['cam2img'] = new_cam2img
        results['img_aug_mat'] = aug_mat
        results['img_shape'] = self.final_size
        results['img_aug_params'] = dict(scale=scale, crop_top=crop_used, zoom=zoom, rotate=rot)
        return results

    def __repr__(self):
        return (f'{self.__class__.__name__}(final_size={self.final_size}, '
                f'resize_scale={self.resize_scale}, crop_top={self.crop_top}, zoom={self.zoom}, '
                f'rotate={self.rotate}, is_train={self.is_train}, '
                f'interpolation={self.interpolation!r}, style={self.style!r})')
