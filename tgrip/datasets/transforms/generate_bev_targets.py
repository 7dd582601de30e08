"""BEV ground truth of a window: segmentation, instance ids, centerness, offsets, backward flow.

Reproduces the TGRIP authors' GT (docs/authors_model.md §3) so IoU / VPQ stay
comparable: every vehicle footprint of every output frame is moved into the *present* ego frame
(yaw-only pose by default), rasterised with :func:`tgrip.geometry.rasterize_footprints` (rounded
corners, OpenCV convex fill in the x-column / y-row image, then transpose + flip), later
annotations overwriting earlier ones. Written by hand because no library builds these targets in
this convention.
"""
import numpy as np
from mmcv.transforms import BaseTransform

from tgrip.structures.nuscenes_constants import VEHICLE_CATEGORIES
from tgrip.geometry import (boxes_bottom_corners, check_matrix, inverse_rigid, metric_to_cell,
                            parse_bev_grid, rasterize_footprints, yaw_only)
from tgrip.registry import TRANSFORMS

# A Gaussian factor below exp(-_GAUSS_CUTOFF) (~1e-13) is treated as 0: the window this gives
# (about 7.4 sigma) makes the windowed max equal to the authors' whole-grid max in float32.
_GAUSS_CUTOFF = 30.0


def _token(info, idx):
    return info.get('token', f'<output frame {idx}>') if isinstance(info, dict) else str(idx)


def _ann_array(ann, key, size, sample_token):
    value = np.asarray(ann.get(key), dtype=np.float64)
    if value.shape != (size, ):
        raise ValueError(f"annotation {ann.get('token', '?')} of sample {sample_token}: '{key}' "
                         f'must have {size} values, got {value.shape}')
    if not np.all(np.isfinite(value)):
        raise ValueError(f"annotation {ann.get('token', '?')} of sample {sample_token}: '{key}' "
                         f'contains NaN or inf: {value.tolist()}')
    return value


@TRANSFORMS.register_module()
class GenerateBEVTargets(BaseTransform):
    """Render the BEV targets of the T_out output frames of a window in the present ego frame.

    Conventions: final layout (H, W) with row 0 = front (+x), column 0 = left (+y),
    cell (r, c) sampling x = x_max - res_x (r + 1), y = y_max - res_y (c + 1). Instance ids are
    assigned per window in first-seen order (frames in order, annotations in order) to every kept
    annotation, drawn or not (so ids need not be contiguous in the maps), 0 = background.

    BEV augmentation direction: ``bev_aug`` is the 4x4 A that maps *augmented-BEV-frame* points to
    *present-ego-frame* points (``aug2ego``). An object point p (present ego frame) is drawn at
    ``A^-1 @ p``; conversely the model's query at augmented grid point v must look at the
    present-ego point ``A @ v`` (and at ``inv(ego_t2ego_present) @ A @ v`` in frame t). This is
    the authors' direction (targets rendered at A^-1 p, §1.8), composed in the present frame (the
    model must not apply A after the ego-motion, their bug B). Identity if absent.

    Required keys:

    - output_infos (list[dict]): T_out sample_info dicts (frames t = -1..4), each with ``token``,
      ``ego2global`` (4, 4) and ``anns`` (list of dicts with ``token``, ``instance_token``,
      ``category``, ``visibility``, global ``translation`` (3,), ``size`` (w, l, h) and
      ``rotation`` (w, x, y, z)).
    - present_ego2global (np.ndarray): (4, 4) LIDAR_TOP ego pose of the present frame.
    - bev_grid (dict): the dataset's grid (``NuScenesBEVDataset`` puts it in every item).

    Optional keys:

    - bev_aug (np.ndarray): (4, 4) ``aug2ego`` rigid BEV augmentation (see above).

    Added keys (numpy, T = T_out):

    - gt_segmentation: (T, H, W) uint8 0/1 vehicle occupancy.
    - gt_instance: (T, H, W) int32 instance ids, 0 = background.
    - gt_centerness: (T, H, W) float32, max over objects of exp(-d^2 / (2 sigma^2)) around the
      unrounded mean of the 4 footprint corners (which may lie off the grid).
    - gt_offset: (T, 2, H, W) float32 round(centre - cell) as (d_row, d_col) on instance cells,
      ``ignore_index`` elsewhere.
    - gt_flow: (T, 2, H, W) float32 backward centripetal flow (d_col, d_row) in cells: on the cells
      of instance k at frame i >= 1, round(centroid of k's drawn cells at frame i-1) - cell; at
      frame 0 the instance's own rounded centroid; ``ignore_index`` on background, at a first
      appearance and where frame i-1 has no drawn cell of k.
    - gt_visibility: (T, H, W) uint8 visibility token 1..4 on instance cells, 255 elsewhere
      (only if ``with_visibility``).
    - gt_instance_tokens (list[str]): ``[id - 1]`` -> instance token.
    - gt_instance_categories (list[str]): ``[id - 1]`` -> category at first appearance.
    - gt_ann_tokens (list[list]): per frame, ``[id - 1]`` -> that frame's annotation token of the
      instance, or None.

    Args:
        categories (Sequence[str]): kept categories (exact names). Default: the 10 nuScenes
            ``vehicle.*`` categories.
        min_visibility (int): keep annotations with visibility token >= this, per frame. 1 keeps all
            (the authors); 2 drops 0-40 % visible ones (FIERY / PowerBEV).
        centerness_sigma (float): Gaussian sigma in cells. Default 3.
        yaw_only (bool): drop roll / pitch of the present ego pose (the authors). Default True.
        with_visibility (bool): also emit ``gt_visibility``. Default True.
        ignore_index (int): value of undefined offsets / flow. Default 255.
    """

    def __init__(self,
                 categories=VEHICLE_CATEGORIES,
                 min_visibility=1,
                 centerness_sigma=3.0,
                 yaw_only=True,
                 with_visibility=True,
                 ignore_index=255):
        if isinstance(categories, str):
            categories = (categories, )
        self.categories = tuple(categories)
        self._category_set = frozenset(self.categories)
        if int(min_visibility) != min_visibility or not 1 <= min_visibility <= 4:
            raise ValueError(f'min_visibility must be an integer in 1..4, got {min_visibility}')
        self.min_visibility = int(min_visibility)
        if not centerness_sigma > 0:
            raise ValueError(f'centerness_sigma must be > 0, got {centerness_sigma}')
        self.centerness_sigma = float(centerness_sigma)
        self.yaw_only = bool(yaw_only)
        self.with_visibility = bool(with_visibility)
        self.ignore_index = ignore_index

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _resolve_grid(results):
        if results.get('bev_grid') is None:
            raise KeyError("GenerateBEVTargets needs results['bev_grid'], the dataset's grid "
                           '(NuScenesBEVDataset(bev_grid=...) puts it in every item)')
        return parse_bev_grid(results['bev_grid'])

    def _select(self, info, idx):
        """Kept annotations of one frame as arrays (after the category / visibility filter)."""
        token = _token(info, idx)
        if not isinstance(info, dict):
            raise ValueError(f'output_infos[{idx}] must be a sample_info dict, got {type(info)}')
        check_matrix(info.get('ego2global'), f'ego2global of sample {token}')
        kept, centers, sizes, quats = [], [], [], []
        for ann in info.get('anns', ()):
            if ann.get('category') not in self._category_set:
                continue
            vis = ann.get('visibility')
            if vis is None:
                raise ValueError(f"annotation {ann.get('token', '?')} of sample {token} has no "
                                 'visibility')
            if int(vis) < self.min_visibility:
                continue
            centers.append(_ann_array(ann, 'translation', 3, token))
            sizes.append(_ann_array(ann, 'size', 3, token))
            quat = _ann_array(ann, 'rotation', 4, token)
            if np.linalg.norm(quat) < 1e-12:
                raise ValueError(f"annotation {ann.get('token', '?')} of sample {token}: "
                                 "'rotation' is a zero quaternion")
            quats.append(quat)
            kept.append(ann)
        if not kept:
            return kept, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4))
        return kept, np.stack(centers), np.stack(sizes), np.stack(quats)

    # ------------------------------------------------------------------ targets
    def _add_centerness(self, heat, centers_rc):
        """Max-combine a Gaussian per centre into ``heat`` (H, W) over a bounding window."""
        height, width = heat.shape
        two_s2 = 2.0 * self.centerness_sigma**2
        radius = np.sqrt(_GAUSS_CUTOFF * two_s2)
        for cr, cc in centers_rc:  # one window per object
            r0, r1 = max(int(np.floor(cr - radius)), 0), min(int(np.ceil(cr + radius)) + 1, height)
            c0, c1 = max(int(np.floor(cc - radius)), 0), min(int(np.ceil(cc + radius)) + 1, width)
            if r0 >= r1 or c0 >= c1:
                continue
            gr = np.exp(-(np.arange(r0, r1) - cr)**2 / two_s2)
            gc = np.exp(-(np.arange(c0, c1) - cc)**2 / two_s2)
            np.maximum(heat[r0:r1, c0:c1], np.outer(gr, gc), out=heat[r0:r1, c0:c1])

    def transform(self, results):
        grid = self._resolve_grid(results)
        infos = results.get('output_infos')
        if not infos:
            raise KeyError("GenerateBEVTargets needs results['output_infos'] (T_out sample_infos)")
        window = next((results[k] for k in ('token', 'sample_token', 'sample_idx')
                       if results.get(k) is not None), '?')
        present = check_matrix(results.get('present_ego2global'),
                               f"present_ego2global of window {window}")
        pose = yaw_only(present) if self.yaw_only else present
        bev_aug = results.get('bev_aug')
        bev_aug = np.eye(4) if bev_aug is None else check_matrix(bev_aug, 'bev_aug')
        # global -> present ego -> augmented BEV frame (objects drawn at A^-1 p).
        global2bev = np.linalg.inv(bev_aug) @ inverse_rigid(pose)

        h, w, n_t = grid.height, grid.width, len(infos)
        ids, tokens, categories = {}, [], []
        per_frame = []
        for i, info in enumerate(infos):
            kept, centers, sizes, quats = self._select(info, i)
            frame_ids = np.empty(len(kept), dtype=np.int64)
            for k, ann in enumerate(kept):
                inst = ann['instance_token']
                if inst not in ids:
                    ids[inst] = len(ids) + 1
                    tokens.append(inst)
                    categories.append(ann['category'])
                frame_ids[k] = ids[inst]
            corners = boxes_bottom_corners(centers, sizes, quats, global2bev)[..., :2]
            per_frame.append((kept, frame_ids, corners))

        n_ids = len(ids)
        instance = np.zeros((n_t, h, w), dtype=np.int32)
        centerness = np.zeros((n_t, h, w), dtype=np.float64)
        offset = np.full((n_t, 2, h, w), self.ignore_index, dtype=np.float32)
        flow = np.full((n_t, 2, h, w), self.ignore_index, dtype=np.float32)
        visibility = np.full((n_t, h, w), 255, dtype=np.uint8)
        ann_tokens = []
        rows = np.arange(h, dtype=np.float64)[:, None]
        cols = np.arange(w, dtype=np.float64)[None, :]
        centroids = []  # per frame: (count, mean row, mean col), each (n_ids + 1,)
        for i, (kept, frame_ids, corners) in enumerate(per_frame):
            rasterize_footprints(corners, grid, values=frame_ids, out=instance[i])
            centre_rc = metric_to_cell(corners.mean(axis=1), grid)  # (N, 2) unrounded
            self._add_centerness(centerness[i], centre_rc)

            # Per-id lookup tables; later annotations win, like the overwrite in the raster.
            lut_r = np.zeros(n_ids + 1)
            lut_c = np.zeros(n_ids + 1)
            lut_vis = np.full(n_ids + 1, 255, dtype=np.uint8)
            lut_r[frame_ids], lut_c[frame_ids] = centre_rc[:, 0], centre_rc[:, 1]
            lut_vis[frame_ids] = [int(a['visibility']) for a in kept]
            frame_tokens = [None] * n_ids
            for k, ann in zip(frame_ids, kept):
                frame_tokens[k - 1] = ann.get('token')
            ann_tokens.append(frame_tokens)

            inst = instance[i]
            fg = inst > 0
            offset[i, 0] = np.where(fg, np.round(lut_r[inst] - rows), self.ignore_index)
            offset[i, 1] = np.where(fg, np.round(lut_c[inst] - cols), self.ignore_index)
            if self.with_visibility:
                visibility[i] = lut_vis[inst]

            flat = inst.ravel()
            count = np.bincount(flat, minlength=n_ids + 1)
            safe = np.maximum(count, 1)
            mean_r = np.bincount(flat, weights=np.broadcast_to(rows, (h, w)).ravel(),
                                 minlength=n_ids + 1) / safe
            mean_c = np.bincount(flat, weights=np.broadcast_to(cols, (h, w)).ravel(),
                                 minlength=n_ids + 1) / safe
            centroids.append((count, mean_r, mean_c))

        for i in range(n_t):
            inst = instance[i]
            ref_count, ref_r, ref_c = centroids[i - 1] if i > 0 else centroids[0]
            valid = (inst > 0) & (ref_count[inst] > 0)
            flow[i, 0] = np.where(valid, np.round(ref_c[inst]) - cols, self.ignore_index)
            flow[i, 1] = np.where(valid, np.round(ref_r[inst]) - rows, self.ignore_index)

        results['gt_segmentation'] = (instance > 0).astype(np.uint8)
        results['gt_instance'] = instance
        results['gt_centerness'] = centerness.astype(np.float32)
        results['gt_offset'] = offset
        results['gt_flow'] = flow
        if self.with_visibility:
            results['gt_visibility'] = visibility
        results['gt_instance_tokens'] = tokens
        results['gt_instance_categories'] = categories
        results['gt_ann_tokens'] = ann_tokens
        return results

    def __repr__(self):
        return (f'{self.__class__.__name__}(categories={self.categories}, '
                f'min_visibility={self.min_visibility}, '
                f'centerness_sigma={self.centerness_sigma}, yaw_only={self.yaw_only}, '
                f'with_visibility={self.with_visibility}, ignore_index={self.ignore_index})')
