"""BEVFormer-style camera -> BEV encoder (hand-written; no compiled ops).

Structure (BEVFormer's): encoder -> :class:`BEVFormerLayer` x L -> {:class:`TemporalSelfAttention`,
:class:`SpatialCrossAttention` -> :class:`tgrip.models.layers.MSDeformAttn3D`} -> FFN. Deformable
attention is our own pure-PyTorch implementation (:mod:`tgrip.models.layers.ms_deform_attn`)
because no library ships one usable on CPU without compiled mmcv.

Grid and temporal design (the choice, documented)
    All T BEV maps live in ONE grid: the present, augmented BEV frame of the window (like
    the authors). Cell (r, c) of every frame describes the same physical place, the
    present-ego point A·v, where v is the cell's sample point in the augmented frame and
    ``A = bev_aug`` (aug2ego). Ego-motion therefore enters *geometrically*: frame t's pillars are
    carried into ego(t) before they are projected into frame t's cameras,

        p_ego(t) = inv(ego2present[t]) · A · v      (augment in the present frame first: the
                                                     authors' bug B is not reproduced)
        p_cam = inv(cam2ego[t, n]) · p_ego(t),   (u, v, w) = cam2img[t, n] · p_cam  (full 3x3)

    and the previous frame's BEV, being in the same grid, is already aligned with the current
    queries: the temporal self-attention at frame t reads frame t-1's final BEV at the same cell
    (no warp, no resampling, no interpolation loss). Frames run oldest -> present; the oldest
    frame's TSA attends to its own query. The output (B, T, C, H, W) is in the present
    augmented grid for every t, as the temporal module and the heads expect.

Pixel convention
    ``cam2img`` is in input-image pixels after augmentation, pixel centres at integer
    coordinates (the image spans [-0.5, W_img - 0.5]). A pixel (u, v) is normalised as
    ((u + 0.5) / W_img, (v + 0.5) / H_img), which is the same ``align_corners=False`` location in
    any stride-s feature map with W_f = W_img / s: no intrinsics rescaling is needed (this also
    avoids the authors' bug A, which rescaled only the diagonal). A point is valid in a camera if
    w > eps and its normalised location lies in [0, 1]^2.

Reference points
    The metric sample point of cell (r, c) is the GT's own sample point (docs/authors_model.md §1):
    x = x_max - res_x (r + 1), y = y_max - res_y (c + 1) (:func:`tgrip.geometry.bev_sample_points`),
    not the cell centre, so queries and targets describe the same place. Pillars stack
    ``pillar_heights`` (ego z, metres) on each (the grid itself is 2-D).

Queries and positional embedding
    Learned queries (H*W, C), init 0.1·N(0, 1), shared by all frames. A separate, factorised
    learned positional embedding: ``pos[r, c] = cat(row_embed[r], col_embed[c])`` with
    row_embed (H, C/2) and col_embed (W, C - C/2), init 0.1·N(0, 1) (H·C/2 + W·C/2 parameters
    instead of another H·W·C). It is added to the query wherever the query steers sampling (the
    offset / weight predictors of TSA and SCA) and to the TSA's current-frame value.

Layers chain (each layer's output is the next layer's query; the authors' bug C is not
reproduced): TSA -> LayerNorm -> SCA -> LayerNorm -> FFN -> LayerNorm (post-norm).

Compatibility options (``configs/official/``: the authors' released checkpoints; each reproduces
one behaviour of their forward that the defaults deliberately change; see docs/official_model.md)
    ``query_as_pos=True``: no separate positional embedding; the learned query itself is added as
        the positional embedding (their queries steer sampling with ``2 * query``).
    ``pillar_xy='cell_centre'``: pillars at the cell centres x = x_max - res (r + 0.5) (their
        query positions, half a cell off the GT sample points).
    ``projection='official'``: their camera projection: the intrinsics are rescaled to the
        feature map by scaling fx, cx, fy, cy only (the skew / rotation terms K[0, 1], K[1, 0] stay
        in input pixels: their bug A, active only under rotation augmentation), a pixel u of the
        stride-s map is normalised as u / W_f (no half-pixel shift), and a point is valid if
        z_cam > 0 and 0 <= u < W_f, 0 <= v < H_f.
    ``aug_order='after_ego'``: the BEV augmentation A is applied after moving to ego(t),
        p = A inv(E_t) v (their bug B; identical at validation, where A = I).
    With ``num_layers=1`` (their 6 declared layers collapse to the last one: every layer read the
    learned query, so only layer 6 reached the output, bug C), the self-attention of
    :class:`BEVDeformableSelfAttention` (no previous frame: frames are encoded independently) and
    the spatial cross-attention with ``mask_invalid_points=False``, the encoder is their view
    transform.
"""
from contextlib import nullcontext
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from torch import nn

from tgrip.geometry.bev_grid import bev_grid_size, bev_sample_points
from tgrip.registry import MODELS

from ..utils.checkpointing import checkpoint_module, use_checkpoint

from .bevformer_layer import BEVFormerLayer  # noqa: F401 (registers it)
from .spatial_cross_attention import SpatialCrossAttention
from .temporal_self_attention import bev_reference_points

PILLAR_XY = ('gt_sample', 'cell_centre')
PROJECTIONS = ('default', 'official')
AUG_ORDERS = ('present_first', 'after_ego')
POSE_INVERSES = ('solve', 'rigid')


def rigid_inverse(matrix: torch.Tensor) -> torch.Tensor:
    """Closed-form inverse of rigid 4x4 transforms ``[R t; 0 1]`` -> ``[R^T, -R^T t; 0 1]``.

    Args:
        matrix (Tensor): (..., 4, 4) with an orthonormal rotation block and last row (0, 0, 0, 1).

    Returns:
        Tensor: (..., 4, 4), the same dtype.
    """
    rot_t = matrix[..., :3, :3].transpose(-1, -2)
    trans = -(rot_t @ matrix[..., :3, 3:])
    top = torch.cat([rot_t, trans], -1)  # (..., 3, 4)
    return torch.cat([top, matrix[..., 3:, :]], -2)

__all__ = ['BEVFormerEncoder', 'rigid_inverse']

DEFAULT_PILLAR_HEIGHTS = tuple(float(z) for z in np.linspace(-3.375, 5.375, 8))


@MODELS.register_module()
class BEVFormerEncoder(nn.Module):
    """Multi-camera, multi-frame image features -> BEV features in the present augmented grid.

    Args:
        bev_grid (dict): ``dict(xbound=(x_min, x_max, res), ybound=...)``, given by the
            detector (``TGRIP(bev_grid=...)``); the grid size (H rows along x, W columns along
            y) comes from it.
        embed_dims (int): C, BEV and image-feature channels.
        num_layers (int): L chained encoder layers.
        num_heads (int): attention heads.
        num_points_self (int): TSA sampling points per head and value level.
        num_points_cross (int): SCA sampling points per Z anchor, head and level.
        pillar_heights (sequence[float]): Z anchor heights in the ego frame (metres); default
            8 values linspace(-3.375, 5.375).
        ffn_dims (int): FFN hidden width.
        dropout (float): dropout of attentions and FFN.
        num_feature_levels (int): image feature levels given to :meth:`forward`.
        history_no_grad (bool): run the past frames (all but the last) under ``torch.no_grad()``
            to save memory (their BEV outputs then carry no gradient). Default off, so every
            parameter is trained through every frame.
        eps (float): minimum projective depth w for a point to count as in front of a camera.
        layer_cfg (dict, optional): extra keyword arguments for every :class:`BEVFormerLayer`
            (e.g. ``self_attn_cfg`` / ``cross_attn_cfg``).
        query_as_pos (bool): use the learned query as its own positional embedding (no
            ``row_embed`` / ``col_embed``); compatibility option, see the module docstring.
        pillar_xy (str): ``'gt_sample'`` (default) or ``'cell_centre'``.
        projection (str): ``'default'`` or ``'official'``.
        aug_order (str): ``'present_first'`` (default) or ``'after_ego'``.
        with_cp (bool): activation checkpointing of every layer of every frame in training
            (recomputed in the backward pass; same result, RNG state preserved for dropout).
        pose_inverse (str): how the projection inverts ``ego2present`` and ``cam2ego``:
            ``'solve'`` (default, ``torch.linalg.solve`` / ``inv``, any invertible matrix) or
            ``'rigid'`` (closed form ``[R t] -> [R^T, -R^T t]``, exact for rigid transforms only,
            which calibration and ego poses are; ONNX has no matrix solve, so exported graphs
            use it). Same result to float rounding on rigid inputs.
    """

    def __init__(self, bev_grid: dict, embed_dims: int = 128, num_layers: int = 6,
                 num_heads: int = 4, num_points_self: int = 8, num_points_cross: int = 1,
                 pillar_heights: Sequence[float] = DEFAULT_PILLAR_HEIGHTS, ffn_dims: int = 1024,
                 dropout: float = 0.1, num_feature_levels: int = 1,
                 history_no_grad: bool = False, eps: float = 1e-5,
                 layer_cfg: Optional[dict] = None, query_as_pos: bool = False,
                 pillar_xy: str = 'gt_sample', projection: str = 'default',
                 aug_order: str = 'present_first', with_cp: bool = False,
                 pose_inverse: str = 'solve'):
        super().__init__()
        self.with_cp = bool(with_cp)
        for name, value, allowed in (('pillar_xy', pillar_xy, PILLAR_XY),
                                     ('projection', projection, PROJECTIONS),
                                     ('aug_order', aug_order, AUG_ORDERS),
                                     ('pose_inverse', pose_inverse, POSE_INVERSES)):
            if value not in allowed:
                raise ValueError(f'BEVFormerEncoder: {name} must be one of {allowed}, got '
                                 f'{value!r}')
        self.query_as_pos = bool(query_as_pos)
        self.pillar_xy = pillar_xy
        self.projection = projection
        self.aug_order = aug_order
        self.pose_inverse = pose_inverse
        self.bev_grid = dict(bev_grid)
        self.bev_h, self.bev_w = bev_grid_size(bev_grid)
        self.embed_dims = embed_dims
        self.num_layers = num_layers
        self.num_feature_levels = num_feature_levels
        self.history_no_grad = history_no_grad
        self.eps = float(eps)
        heights = [float(z) for z in pillar_heights]
        if not heights:
            raise ValueError('pillar_heights must contain at least one height')
        self.num_z_anchors = len(heights)

        num_cells = self.bev_h * self.bev_w
        self.bev_queries = nn.Parameter(torch.empty(num_cells, embed_dims))
        if self.query_as_pos:
            self.row_embed = self.col_embed = None
        else:
            self.row_embed = nn.Parameter(torch.empty(self.bev_h, embed_dims // 2))
            self.col_embed = nn.Parameter(torch.empty(self.bev_w, embed_dims - embed_dims // 2))

        xy = bev_sample_points(bev_grid)
        if pillar_xy == 'cell_centre':
            # sample points are the cells' (+x, +y) far corners; centres are half a cell nearer
            res = np.array([float(bev_grid['xbound'][2]), float(bev_grid['ybound'][2])])
            xy = xy + 0.5 * res
        xy = torch.from_numpy(np.ascontiguousarray(xy).reshape(num_cells, 1, 2))
        z = torch.tensor(heights, dtype=torch.float64).view(1, -1, 1)
        pillars = torch.cat([xy.expand(-1, len(heights), -1), z.expand(num_cells, -1, -1),
                             torch.ones(num_cells, len(heights), 1, dtype=torch.float64)], -1)
        # (H*W*Z, 4) homogeneous augmented-frame points, query-major (q = r W + c), then anchor.
        # A float64 CPU master copy, not a buffer: ``module.half()`` must not round metres.
        self._pillar_points = pillars.reshape(-1, 4)
        self._pillar_cache = {}

        layer = dict(type='BEVFormerLayer', embed_dims=embed_dims, num_heads=num_heads,
                     num_points_self=num_points_self, num_z_anchors=self.num_z_anchors,
                     num_points_cross=num_points_cross, num_feature_levels=num_feature_levels,
                     ffn_dims=ffn_dims, dropout=dropout)
        layer.update(layer_cfg or {})
        self.layers = nn.ModuleList([MODELS.build(dict(layer)) for _ in range(num_layers)])
        self.init_weights()

    def init_weights(self):
        """Queries and positional embedding 0.1·N(0, 1); layers their own init."""
        for p in (self.bev_queries, self.row_embed, self.col_embed):
            if p is not None:
                nn.init.normal_(p, std=0.1)
        for layer in self.layers:
            if hasattr(layer, 'init_weights'):
                layer.init_weights()

    def pillar_points(self, device, dtype) -> torch.Tensor:
        """(H*W*Z, 4) homogeneous pillar anchors (x, y, z, 1) in the augmented BEV frame."""
        key = (str(device), dtype)
        if key not in self._pillar_cache:
            self._pillar_cache = {key: self._pillar_points.to(device=device, dtype=dtype)}
        return self._pillar_cache[key]

    @property
    def bev_shape(self) -> Tuple[int, int]:
        """(H, W) of the BEV grid."""
        return self.bev_h, self.bev_w

    def positional_embedding(self) -> torch.Tensor:
        """(H*W, C) learned positional embedding, row-major (the queries if ``query_as_pos``)."""
        if self.query_as_pos:
            return self.bev_queries
        h, w = self.bev_shape
        return torch.cat([self.row_embed[:, None].expand(h, w, -1),
                          self.col_embed[None].expand(h, w, -1)], -1).reshape(h * w, -1)

    def project_pillars(self, cam2img: torch.Tensor, cam2ego: torch.Tensor,
                        ego2present: torch.Tensor, bev_aug: Optional[torch.Tensor],
                        img_shape: Sequence[int],
                        feat_shape: Optional[Sequence[int]] = None
                        ) -> Tuple[torch.Tensor, torch.Tensor]:
        """Project every pillar anchor into every camera of every frame.

        Args:
            cam2img (Tensor): (B, T, N, 3, 3) intrinsics in input-image pixels.
            cam2ego (Tensor): (B, T, N, 4, 4).
            ego2present (Tensor): (B, T, 4, 4) ego(t) -> ego(present).
            bev_aug (Tensor, optional): (B, 4, 4) A = aug2ego; None = identity.
            img_shape (tuple[int, int]): (H_img, W_img) of the input images.
            feat_shape (tuple[int, int], optional): (H_f, W_f) of the (first) feature level;
                needed by ``projection='official'`` (which normalises by the feature size).

        Returns:
            tuple[Tensor, Tensor]: reference points (B, T, N, H*W, Z, 2) normalised image
            ``(x, y)``, and the validity mask (B, T, N, H*W, Z) bool. Computed in float32 (or
            float64 for float64 inputs) with autocast off.
        """
        bs, num_frames, num_cams = cam2img.shape[:3]
        dtype = torch.promote_types(cam2img.dtype, torch.float32)
        device = cam2img.device
        img_h, img_w = (float(s) for s in img_shape)
        with torch.autocast(device_type=device.type, enabled=False):
            if bev_aug is None:
                bev_aug = torch.eye(4, dtype=dtype, device=device).expand(bs, 4, 4)
            ego2present = ego2present.to(dtype)
            aug = bev_aug.to(dtype)[:, None]
            if self.pose_inverse == 'rigid':
                present2ego_t = rigid_inverse(ego2present)
                if self.aug_order == 'present_first':
                    aug2ego_t = present2ego_t @ aug  # inv(E_t) A, (B, T, 4, 4)
                else:
                    aug2ego_t = aug @ present2ego_t  # A inv(E_t)
                aug2cam = rigid_inverse(cam2ego.to(dtype)) @ aug2ego_t[:, :, None]  # (B,T,N,4,4)
            elif self.aug_order == 'present_first':
                aug2ego_t = torch.linalg.solve(ego2present, aug)  # inv(E_t) A, (B, T, 4, 4)
                aug2cam = torch.linalg.solve(cam2ego.to(dtype), aug2ego_t[:, :, None])
            else:
                aug2ego_t = aug @ torch.linalg.inv(ego2present)  # A inv(E_t)
                aug2cam = torch.linalg.solve(cam2ego.to(dtype), aug2ego_t[:, :, None])
            if self.projection == 'default':
                proj = cam2img.to(dtype) @ aug2cam[..., :3, :]  # (B, T, N, 3, 4)
                uvw = torch.einsum('btnij,pj->btnpi', proj, self.pillar_points(device, dtype))
                depth = uvw[..., 2]
                denom = depth.clamp(min=self.eps)
                x = (uvw[..., 0] / denom + 0.5) / img_w
                y = (uvw[..., 1] / denom + 0.5) / img_h
                valid = (depth > self.eps) & (x >= 0) & (x <= 1) & (y >= 0) & (y <= 1)
            else:
                if feat_shape is None:
                    raise ValueError("BEVFormerEncoder: projection='official' needs feat_shape")
                feat_h, feat_w = (float(s) for s in feat_shape)
                # their single downsample factor (input width / feature width, 8 for EfficientViT)
                scale = torch.ones(3, 3, dtype=dtype, device=device)
                scale[0, 0] = scale[0, 2] = scale[1, 1] = scale[1, 2] = feat_w / img_w
                k_feat = cam2img.to(dtype) * scale
                cam = torch.einsum('btnij,pj->btnpi', aug2cam[..., :3, :],
                                   self.pillar_points(device, dtype))
                depth = cam[..., 2]
                uvw = torch.einsum('btnij,btnpj->btnpi', k_feat, cam)
                denom = uvw[..., 2].clamp(min=1e-6)
                u, v = uvw[..., 0] / denom, uvw[..., 1] / denom
                valid = (depth > 0) & (u >= 0) & (u < feat_w) & (v >= 0) & (v < feat_h)
                x, y = u / feat_w, v / feat_h
            ref = torch.stack([x, y], -1)
        shape = (bs, num_frames, num_cams, self.bev_h * self.bev_w, self.num_z_anchors)
        return ref.view(*shape, 2), valid.view(*shape)

    def packed_slots(self, num_cams: int) -> Optional[int]:
        """Slots of the spatial cross-attention's packed camera plan for ``num_cams`` cameras
        (the bound on a frame's visible (camera, query) pairs), or None for other plans."""
        scas = [getattr(layer, 'cross_attn', None) for layer in self.layers]
        slots = {sca.max_pairs(num_cams, self.bev_h * self.bev_w) for sca in scas
                 if isinstance(sca, SpatialCrossAttention) and sca.plan_mode == 'packed'}
        return min(slots) if slots else None

    def camera_pairs(self, cam2img: torch.Tensor, cam2ego: torch.Tensor,
                     ego2present: torch.Tensor, bev_aug: Optional[torch.Tensor],
                     img_shape: Sequence[int],
                     feat_shape: Optional[Sequence[int]] = None) -> torch.Tensor:
        """(B, T) int64: each frame's visible (camera, query) pairs (arguments of
        :meth:`project_pillars`), which must not exceed :meth:`packed_slots`."""
        _, mask = self.project_pillars(cam2img, cam2ego, ego2present, bev_aug, img_shape,
                                       feat_shape)
        return SpatialCrossAttention.pair_counts(mask)

    def _levels(self, img_feats: Union[torch.Tensor, Sequence[torch.Tensor]]) -> List[torch.Tensor]:
        feats = [img_feats] if isinstance(img_feats, torch.Tensor) else list(img_feats)
        if len(feats) != self.num_feature_levels:
            raise ValueError(f'expected {self.num_feature_levels} image feature level(s), got '
                             f'{len(feats)}')
        for f in feats:
            if f.dim() != 6 or f.shape[3] != self.embed_dims:
                raise ValueError('image features must be (B, T, N, C, H, W) with C = embed_dims '
                                 f'= {self.embed_dims}, got {tuple(f.shape)}')
        return feats

    def forward(self, img_feats: Union[torch.Tensor, Sequence[torch.Tensor]],
                cam2img: torch.Tensor, cam2ego: torch.Tensor, ego2present: torch.Tensor,
                bev_aug: Optional[torch.Tensor], img_shape: Sequence[int]) -> torch.Tensor:
        """
        Args:
            img_feats (Tensor | list[Tensor]): (B, T, N, C, H_f, W_f) per level (any stride).
            cam2img (Tensor): (B, T, N, 3, 3) intrinsics in augmented input-image pixels.
            cam2ego (Tensor): (B, T, N, 4, 4).
            ego2present (Tensor): (B, T, 4, 4) ego(t) -> ego(present) (identity for t = T-1).
            bev_aug (Tensor, optional): (B, 4, 4) aug2ego; None = identity.
            img_shape (tuple[int, int]): (H_img, W_img).

        Returns:
            Tensor: (B, T, C, H, W) BEV features, every frame in the present augmented grid,
            row 0 = front, column 0 = left.
        """
        feats = self._levels(img_feats)
        bs, num_frames = feats[0].shape[:2]
        h, w = self.bev_shape
        ref_cam, bev_mask = self.project_pillars(cam2img, cam2ego, ego2present, bev_aug,
                                                 img_shape, feats[0].shape[-2:])
        # Queries stay in the parameters' dtype (autocast handles mixed precision); reference
        # points stay in the float32 (or float64) projection dtype, never bf16 / fp16.
        query0 = self.bev_queries[None].expand(bs, -1, -1)
        pos = self.positional_embedding()[None].expand(bs, -1, -1)
        ref_bev = bev_reference_points(h, w, ref_cam.device, ref_cam.dtype)
        ref_bev = ref_bev[None].expand(bs, -1, -1)

        # The SCA's camera plan depends only on the frame's projections: computed once per frame
        # and shared by the layers (when they all use SpatialCrossAttention with one plan).
        planners = [getattr(layer, 'cross_attn', None) for layer in self.layers]
        share_plan = all(isinstance(sca, SpatialCrossAttention) for sca in planners) and \
            len({sca.plan_key for sca in planners}) == 1
        outputs, prev = [], None
        for t in range(num_frames):
            past = t < num_frames - 1
            ctx = torch.no_grad() if (self.history_no_grad and past) else nullcontext()
            with ctx:
                value, shapes = SpatialCrossAttention.flatten_img_feats([f[:, t] for f in feats])
                query = query0
                use_cp = use_checkpoint(self, self.with_cp)
                plan = planners[0].plan(ref_cam[:, t], bev_mask[:, t]) if share_plan else None
                for layer in self.layers:
                    args = (query, (h, w), value, shapes, ref_cam[:, t], bev_mask[:, t])
                    kwargs = dict(prev_bev=prev, query_pos=pos, reference_points_bev=ref_bev,
                                  camera_plan=plan)
                    query = checkpoint_module(layer, *args, **kwargs) if use_cp \
                        else layer(*args, **kwargs)
            outputs.append(query)
            prev = query
        bev = torch.stack(outputs, 1)  # (B, T, H*W, C)
        return bev.view(bs, num_frames, h, w, -1).permute(0, 1, 4, 2, 3).contiguous()
