"""Network outputs -> temporally consistent BEV instance id maps (TGRIP / PowerBEV style).

Hand-written from docs/authors_model.md §7: the centre-NMS / nearest-centre
grouping / backward-flow warping post-processing of PowerBEV and TGRIP is not shipped by any
library. Pure torch, batched, on the inputs' device; no Python loop over cells (loops over the
batch for the variable number of centres, and over frames for the warping chain).

Algorithm (defaults = the authors' ``configs/val.yaml``):

1. Foreground of every frame = argmax over the 2 segmentation logits == 1 (ties -> background,
   ``torch.argmax`` returns the first maximum).
2. Centre heatmap at ``centre_frame`` (output frame 0, t = -1):
   ``'prob+centerness'`` (TGRIP) = softmax vehicle probability + centerness (range 0..2);
   ``'prob'`` (PowerBEV, and TGRIP before 2026-05-18) = probability only;
   ``'centerness'`` = centerness only (FIERY's centre source, but see "known gaps").
3. Centres: heat <= ``conf_threshold`` is set to -1, a k x k max-pool (stride 1, padding
   (k-1)/2) keeps the cells equal to their window maximum and > 0. Ties survive (a plateau gives
   several centres). k = ``nms_kernel`` (5 = TGRIP long), or ``None`` -> round(350 / extent)
   (PowerBEV: 7 for ±50 m, 23 for ±15 m). At most ``max_centres``: ``centre_order='score'``
   keeps the highest scores (ties -> lower raster index); ``'raster'`` keeps the first in
   raster order (the authors' truncation). Either way the kept centres are numbered in raster
   order, so with <= max_centres centres both orders give identical output.
4. Present frame (``present_frame`` = 1, t = 0): every foreground cell p gets the id of the
   centre nearest to p + flow(p) (Euclidean in cells, no distance gate, ties -> the lower
   centre number); ids are then made consecutive 1..n in centre order (a centre that wins no
   foreground cell loses its number).
5. Later frames t = 1..4: id(t) = id(t-1) sampled at p + flow_t(p) by nearest neighbour (round
   half to even, as ``grid_sample(mode='nearest', align_corners=True, padding_mode='zeros')``;
   computed in exact cell arithmetic instead of through normalised coordinates), times the
   foreground of t. Samples outside the grid give 0. Objects first appearing after t = 0 never
   get an id; a foreground cell whose warp lands on background stays 0.
6. Frames before ``present_frame`` (frame 0, t = -1) are all zeros in the output; metrics use
   frames 1..5.

Flow convention: channel 0 = Δcolumn, channel 1 = Δrow, backward (frame i -> where its instance's
centre was at frame i-1). Values equal to ``flow_ignore`` (255, GT-style) are replaced by 0.

Known gaps: FIERY's own post-processing (per-frame centres + offsets grouping, Hungarian linking
with forward flow) is not implemented; ``centre_mode='centerness'`` only reuses its centre source.
"""
from typing import List, Optional

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    'nms_kernel_from_extent', 'centre_heatmap', 'find_instance_centres', 'group_pixels',
    'warp_instance_ids', 'predict_instances'
]

_CENTRE_MODES = ('prob+centerness', 'prob', 'centerness')


def nms_kernel_from_extent(spatial_extent: float) -> int:
    """PowerBEV's automatic NMS kernel: round(350 / extent), extent = half-range in metres."""
    k = int(round(350.0 / float(spatial_extent)))
    return k if k % 2 == 1 else k + 1  # max-pool with symmetric padding needs an odd kernel


def centre_heatmap(segmentation_logits: Tensor,
                   centerness: Optional[Tensor],
                   centre_mode: str = 'prob+centerness',
                   centre_frame: int = 0) -> Tensor:
    """Centre score map of one frame.

    Args:
        segmentation_logits (Tensor): (B, T, 2, H, W) logits.
        centerness (Tensor, optional): (B, T, 1, H, W) post-sigmoid centerness (needed unless
            ``centre_mode='prob'``).
        centre_mode (str): 'prob+centerness' | 'prob' | 'centerness'.
        centre_frame (int): output frame whose maps are used. Default 0 (t = -1).

    Returns:
        Tensor: (B, H, W) float scores.
    """
    if centre_mode not in _CENTRE_MODES:
        raise ValueError(f'centre_mode must be one of {_CENTRE_MODES}, got {centre_mode!r}')
    if centre_mode != 'prob' and centerness is None:
        raise ValueError(f"centre_mode={centre_mode!r} needs the centerness output")
    heat = 0
    if centre_mode != 'centerness':
        heat = segmentation_logits[:, centre_frame].float().softmax(dim=1)[:, 1]
    if centre_mode != 'prob':
        heat = heat + centerness[:, centre_frame, 0].float()
    return heat


def find_instance_centres(heatmap: Tensor,
                          conf_threshold: float = 0.1,
                          nms_kernel: int = 5,
                          max_centres: int = 100,
                          centre_order: str = 'score') -> List[Tensor]:
    """Max-pool NMS peaks of a score map.

    Args:
        heatmap (Tensor): (B, H, W) scores.
        conf_threshold (float): scores <= this are never centres.
        nms_kernel (int): odd max-pool window size.
        max_centres (int): most centres kept per sample.
        centre_order (str): 'score' (highest scores, ties -> raster order) or 'raster' (first
            in raster order) when more than ``max_centres`` peaks exist.

    Returns:
        list[Tensor]: per sample a (N_b, 2) int64 tensor of (row, col), in raster order.
    """
    if heatmap.dim() != 3:
        raise ValueError(f'heatmap must be (B, H, W), got {tuple(heatmap.shape)}')
    if nms_kernel < 1 or nms_kernel % 2 == 0:
        raise ValueError(f'nms_kernel must be a positive odd integer, got {nms_kernel}')
    if centre_order not in ('score', 'raster'):
        raise ValueError(f"centre_order must be 'score' or 'raster', got {centre_order!r}")
    h, w = heatmap.shape[-2:]
    scores = torch.where(heatmap > conf_threshold, heatmap, heatmap.new_full((), -1.0))
    pooled = F.max_pool2d(scores[:, None], nms_kernel, stride=1,
                          padding=(nms_kernel - 1) // 2)[:, 0]
    peaks = (scores == pooled) & (scores > 0)
    centres = []
    for b in range(heatmap.shape[0]):
        flat = peaks[b].flatten().nonzero().squeeze(1)  # raster order
        if flat.numel() > max_centres:
            if centre_order == 'score':
                # stable sort: equal scores keep raster order, so ties go to the lower index
                order = torch.sort(scores[b].flatten()[flat], descending=True, stable=True)[1]
                flat = flat[order[:max_centres]].sort()[0]
            else:
                flat = flat[:max_centres]
        centres.append(torch.stack((flat // w, flat % w), dim=1))
    return centres


def _cell_grid(h: int, w: int, device: torch.device) -> Tensor:
    """(2, H, W) float (row, col) of every cell."""
    rows = torch.arange(h, device=device, dtype=torch.float32)
    cols = torch.arange(w, device=device, dtype=torch.float32)
    return torch.stack(torch.meshgrid(rows, cols, indexing='ij'))


def _clean_flow(flow: Tensor, flow_ignore: Optional[float]) -> Tensor:
    flow = flow.float()
    if flow_ignore is not None:
        flow = flow.masked_fill(flow == flow_ignore, 0.0)
    return flow


def group_pixels(centres: List[Tensor],
                 flow: Tensor,
                 foreground: Tensor,
                 flow_ignore: Optional[float] = 255) -> Tensor:
    """Assign every foreground cell to the centre nearest to its flow target.

    Args:
        centres (list[Tensor]): per sample (N_b, 2) (row, col), in id order.
        flow (Tensor): (B, 2, H, W) backward flow of the frame (channel 0 = Δcol, 1 = Δrow).
        foreground (Tensor): (B, H, W) bool.
        flow_ignore (float, optional): flow value treated as 0.

    Returns:
        Tensor: (B, H, W) int64 ids, consecutive 1..n per sample in centre order, 0 = none.
    """
    b, _, h, w = flow.shape
    flow = _clean_flow(flow, flow_ignore)
    grid = _cell_grid(h, w, flow.device)
    target = grid + flow.flip(1)  # (B, 2, H, W) as (row, col)
    ids = torch.zeros((b, h, w), dtype=torch.long, device=flow.device)
    for i in range(b):
        fg = foreground[i].flatten()
        if centres[i].numel() == 0 or not bool(fg.any()):
            continue
        pts = target[i].flatten(1).t()[fg]  # (N_fg, 2)
        # no mm-based distance: exact distances keep the tie-break (lower centre) deterministic
        dist = torch.cdist(pts[None], centres[i].to(pts)[None],
                           compute_mode='donot_use_mm_for_euclid_dist')[0]
        raw = dist.argmin(dim=1) + 1
        # consecutive ids 1..n in centre order
        ids[i].view(-1)[fg] = torch.unique(raw, sorted=True, return_inverse=True)[1] + 1
    return ids


def warp_instance_ids(ids: Tensor, flow: Tensor, flow_ignore: Optional[float] = 255) -> Tensor:
    """Nearest-neighbour backward warp of an id map: out(p) = ids(round(p + flow(p))).

    Args:
        ids (Tensor): (B, H, W) int ids of the previous frame.
        flow (Tensor): (B, 2, H, W) backward flow of the current frame (Δcol, Δrow).
        flow_ignore (float, optional): flow value treated as 0.

    Returns:
        Tensor: (B, H, W) ids (0 where the sample falls outside the grid).
    """
    b, h, w = ids.shape
    flow = _clean_flow(flow, flow_ignore)
    grid = _cell_grid(h, w, flow.device)
    src_row = torch.round(grid[0] + flow[:, 1]).long()  # round half to even, like nearbyint
    src_col = torch.round(grid[1] + flow[:, 0]).long()
    inside = (src_row >= 0) & (src_row < h) & (src_col >= 0) & (src_col < w)
    flat = (src_row.clamp(0, h - 1) * w + src_col.clamp(0, w - 1)).flatten(1)
    warped = ids.flatten(1).gather(1, flat).view(b, h, w)
    return torch.where(inside, warped, warped.new_zeros(()))


def predict_instances(segmentation_logits: Tensor,
                      flow: Tensor,
                      centerness: Optional[Tensor] = None,
                      conf_threshold: float = 0.1,
                      nms_kernel: Optional[int] = 5,
                      max_centres: int = 100,
                      centre_mode: str = 'prob+centerness',
                      centre_order: str = 'score',
                      spatial_extent: Optional[float] = None,
                      centre_frame: int = 0,
                      present_frame: int = 1,
                      flow_ignore: Optional[float] = 255) -> Tensor:
    """Instance ids over the output frames (see the module docstring for the algorithm).

    Args:
        segmentation_logits (Tensor): (B, T, 2, H, W) logits.
        flow (Tensor): (B, T, 2, H, W) backward flow in cells (Δcol, Δrow).
        centerness (Tensor, optional): (B, T, 1, H, W) post-sigmoid centerness.
        conf_threshold (float): centre score threshold. Default 0.1.
        nms_kernel (int, optional): NMS window. Default 5 (TGRIP long; 13 short). None ->
            round(350 / spatial_extent) (PowerBEV).
        max_centres (int): at most this many centres. Default 100.
        centre_mode (str): 'prob+centerness' (TGRIP) | 'prob' (PowerBEV) | 'centerness'.
        centre_order (str): which centres survive the ``max_centres`` cut: 'score' | 'raster'.
        spatial_extent (float, optional): half-range in metres (50 long, 15 short), for
            ``nms_kernel=None``.
        centre_frame (int): frame of the centre heatmap. Default 0 (t = -1).
        present_frame (int): frame grouped by nearest centre. Default 1 (t = 0).
        flow_ignore (float, optional): flow value treated as 0. Default 255.

    Returns:
        Tensor: (B, T, H, W) int64 ids; frames before ``present_frame`` are 0.
    """
    if segmentation_logits.dim() != 5 or flow.dim() != 5:
        raise ValueError('predict_instances: segmentation_logits and flow must be '
                         '(B, T, C, H, W)')
    b, t, _, h, w = segmentation_logits.shape
    if flow.shape != (b, t, 2, h, w):
        raise ValueError(f'predict_instances: flow {tuple(flow.shape)} does not match '
                         f'segmentation {tuple(segmentation_logits.shape)}')
    if nms_kernel is None:
        if spatial_extent is None:
            raise ValueError('predict_instances: nms_kernel=None needs spatial_extent')
        nms_kernel = nms_kernel_from_extent(spatial_extent)
    foreground = segmentation_logits.argmax(dim=2) == 1  # (B, T, H, W)
    heat = centre_heatmap(segmentation_logits, centerness, centre_mode, centre_frame)
    centres = find_instance_centres(heat, conf_threshold, nms_kernel, max_centres, centre_order)
    out = torch.zeros((b, t, h, w), dtype=torch.long, device=segmentation_logits.device)
    ids = group_pixels(centres, flow[:, present_frame], foreground[:, present_frame],
                       flow_ignore)
    out[:, present_frame] = ids
    for i in range(present_frame + 1, t):
        ids = warp_instance_ids(ids, flow[:, i], flow_ignore) * foreground[:, i]
        out[:, i] = ids
    return out
