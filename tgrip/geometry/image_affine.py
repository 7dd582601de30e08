"""3x3 image-plane affines for the multi-view image augmentation (pure numpy).

Pixel convention (used by every function here, by ``cv2.warpAffine`` and by the nuScenes devkit's
projection ``p = K @ X / z``): pixel ``(col, row)`` has its centre at the integer coordinate
``(x, y) = (col, row)`` and covers ``[x - 0.5, x + 0.5] x [y - 0.5, y + 0.5]``; x grows to the right
and y downwards. An image of size ``(H, W)`` therefore spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``
and its centre is ``((W - 1) / 2, (H - 1) / 2)``.

A matrix ``A`` maps homogeneous input-pixel coordinates to output-pixel coordinates:
``[x', y', 1] = A @ [x, y, 1]``; intrinsics follow as ``K' = A @ K`` (a full 3x3 product, so the
off-diagonal terms a rotation creates are kept).

Resizing is *centre aligned* (like ``cv2.resize`` and libjpeg's reduced-size DCT decoding, which we
measured): ``x' = s (x + 0.5) - 0.5``, i.e. a pure scaling of the *edge* coordinates ``x + 0.5``.
This makes resizes compose exactly: decoding at 1/2 and then resizing by ``s / 0.5`` is the same
affine as resizing the full-size file by ``s``.
"""
import math

import numpy as np

__all__ = [
    'scale_matrix', 'translate_matrix', 'rotate_about', 'zoom_about', 'resize_matrix',
    'compose_image_aug', 'transform_pixels', 'check_affine', 'authors_image_aug'
]


def scale_matrix(sx, sy=None):
    """Scaling about the coordinate origin: ``x' = sx x``, ``y' = sy y``.

    Args:
        sx (float): x scale.
        sy (float, optional): y scale; ``sx`` if omitted.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    sy = sx if sy is None else sy
    return np.array([[sx, 0., 0.], [0., sy, 0.], [0., 0., 1.]], dtype=np.float64)


def translate_matrix(tx, ty):
    """Translation ``x' = x + tx``, ``y' = y + ty``.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    return np.array([[1., 0., tx], [0., 1., ty], [0., 0., 1.]], dtype=np.float64)


def rotate_about(angle_deg, center):
    """Rotation of the image content by ``angle_deg`` about ``center``.

    A positive angle turns the content counter-clockwise as seen on screen (y axis down), the
    convention of ``cv2.getRotationMatrix2D``.

    Args:
        angle_deg (float): angle in degrees.
        center (tuple[float, float]): ``(x, y)`` pixel coordinates of the fixed point.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    rot = np.array([[c, s, 0.], [-s, c, 0.], [0., 0., 1.]], dtype=np.float64)
    cx, cy = center
    return translate_matrix(cx, cy) @ rot @ translate_matrix(-cx, -cy)


def zoom_about(zoom, center):
    """Isotropic magnification by ``zoom`` (> 1 enlarges the content) about ``center``.

    Args:
        zoom (float): magnification factor.
        center (tuple[float, float]): ``(x, y)`` pixel coordinates of the fixed point.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    cx, cy = center
    return translate_matrix(cx, cy) @ scale_matrix(zoom) @ translate_matrix(-cx, -cy)


def resize_matrix(sx, sy=None):
    """Centre-aligned resize of an image by ``(sx, sy)``: ``x' = sx (x + 0.5) - 0.5``.

    This is the geometry of ``cv2.resize`` and of PIL/libjpeg draft decoding at 1/2, 1/4, 1/8.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    sy = sx if sy is None else sy
    return translate_matrix(-0.5, -0.5) @ scale_matrix(sx, sy) @ translate_matrix(0.5, 0.5)


def compose_image_aug(src_hw, final_hw, scale, crop_top=None, zoom=1.0, rot_deg=0.0):
    """The single affine of one image's augmentation, original-file pixels -> output pixels.

    Steps, in order (all folded into one matrix):

    1. resize the ``src_hw`` image by ``scale`` (centre aligned, see :func:`resize_matrix`);
    2. cut a ``final_hw`` window out of the resized image: horizontally centred; vertically its
       top edge sits ``crop_top * resized_H`` rows below the resized image's top (a "sky crop"),
       or, with ``crop_top=None``, the window is bottom aligned, i.e. exactly
       ``resized_H - final_H`` rows are dropped at the top (the deterministic validation crop).
       Parts of the window outside the resized image become border (black) pixels;
    3. magnify by ``zoom`` about the output-image centre;
    4. rotate by ``rot_deg`` (counter-clockwise on screen) about the output-image centre.

    Example: ``compose_image_aug((900, 1600), (448, 800), 0.5)`` drops the top 2 rows of the
    800x450 resize: ``x' = 0.5 x - 0.25``, ``y' = 0.5 y - 2.25``.

    Args:
        src_hw (tuple[int, int]): ``(H, W)`` of the original image file.
        final_hw (tuple[int, int]): ``(H, W)`` of the output image.
        scale (float): resize factor relative to ``src_hw``.
        crop_top (float, optional): fraction of the resized height dropped at the top, or
            ``None`` for the bottom-aligned crop.
        zoom (float): magnification about the output centre.
        rot_deg (float): rotation in degrees about the output centre.

    Returns:
        np.ndarray: (3, 3) float64 affine ``A`` with ``p_out = A @ p_src``.
    """
    src_h, src_w = src_hw
    out_h, out_w = final_hw
    if scale <= 0 or zoom <= 0:
        raise ValueError(f'scale and zoom must be positive, got scale={scale}, zoom={zoom}')
    res_h, res_w = src_h * scale, src_w * scale
    left = (res_w - out_w) / 2.0
    top = res_h - out_h if crop_top is None else crop_top * res_h
    center = ((out_w - 1) / 2.0, (out_h - 1) / 2.0)
    # Crop is a pure shift in either pixel convention, so it composes after the resize directly.
    return (rotate_about(rot_deg, center) @ zoom_about(zoom, center)
            @ translate_matrix(-left, -top) @ resize_matrix(scale))


def transform_pixels(mat, pts):
    """Apply a 3x3 affine (or homography) to pixel coordinates.

    Args:
        mat (np.ndarray): (3, 3).
        pts (array-like): (..., 2) ``(x, y)`` coordinates.

    Returns:
        np.ndarray: (..., 2) float64.
    """
    pts = np.asarray(pts, dtype=np.float64)
    hom = np.concatenate([pts, np.ones(pts.shape[:-1] + (1, ))], axis=-1) @ np.asarray(mat).T
    return hom[..., :2] / hom[..., 2:3]


def check_affine(mat, name='affine'):
    """Return ``mat`` as a (3, 3) float64 array after checking it is a finite, invertible affine.

    Raises:
        ValueError: wrong shape, NaN / inf, last row not ``(0, 0, 1)`` or singular.
    """
    arr = np.asarray(mat, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ValueError(f'{name} must have shape (3, 3), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains NaN or inf: {arr.tolist()}')
    if not np.allclose(arr[2], (0., 0., 1.)):
        raise ValueError(f'{name} is not affine (last row {arr[2].tolist()})')
    if abs(np.linalg.det(arr[:2, :2])) < 1e-12:
        raise ValueError(f'{name} is singular: {arr.tolist()}')
    return arr


def authors_image_aug(ori_hw, final_hw, scale, crop_sky, crop_zoom, rotate_deg):
    """The authors' image affine (their training and validation draw), as they compute it.

    Their matrix uses pixel *corner* coordinates, does not centre the resize, adds the sky crop
    to the resized height and stretches the cropped height onto the output height (at validation
    1600x900 -> 448x800: ``x' = 0.5 x``, ``y' = 0.5103 y - 11.23``: 22 top rows of the file dropped,
    the rest stretched by about 2 %). Reproduced for their checkpoints only
    (``MultiViewImageAug(style='authors')``).

    Args:
        ori_hw (tuple[int, int]): (H, W) of the file.
        final_hw (tuple[int, int]): output (H, W).
        scale (float): resize factor.
        crop_sky (int): their sky crop in resized rows (added to the resized height).
        crop_zoom (tuple): their zoom box (x0, y0, x1, y1) in resized pixels.
        rotate_deg (float): rotation in degrees about the output centre (their sign).

    Returns:
        np.ndarray: (3, 3) file pixel -> output pixel.
    """
    res_w, res_h = ori_hw[1] * scale, ori_hw[0] * scale
    out_h, out_w = final_hw
    sx = out_w / (crop_zoom[2] - crop_zoom[0])
    sy = out_h / (crop_zoom[3] - crop_zoom[1])
    mat = np.eye(3)
    mat[:2, :2] *= scale
    mat[0, :2] *= sx
    mat[1, :2] *= sy
    mat[0, 2] += (out_w - res_w * sx) / 2
    mat[1, 2] += (out_h - (res_h + crop_sky) * sy) / 2
    theta = -rotate_deg * np.pi / 180
    c, s = np.cos(theta), np.sin(theta)
    x, y = out_w / 2, out_h / 2
    rot = np.array([[c, -s, -x * c + y * s + x], [s, c, -x * s - y * c + y], [0., 0., 1.]])
    return rot @ mat
