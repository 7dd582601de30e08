"""Semantic BEV maps as pictures: a PCA of (D, H, W) features to RGB (a shared basis for the
teacher target and the prediction), cosine-similarity maps against text embeddings, and the
cells a similarity picture keeps."""
from typing import Optional

import numpy as np
import torch

from .bev_drawing import heatmap, to_numpy

__all__ = ['pca_basis', 'pca_rgb', 'semantic_target_map', 'cosine_similarity_cells',
           'cosine_similarity_map', 'predicted_vehicle_cells', 'similarity_picture',
           'OFF_CELL_GREY']


def _unit_cells(feats: torch.Tensor) -> torch.Tensor:
    """(D, H, W) -> the same with every cell scaled to unit norm (zero cells stay zero): the
    cosine loss ignores the scale, so the pictures do too."""
    return feats / feats.norm(dim=0, keepdim=True).clamp_min(1e-12)


def pca_basis(features, mask=None, unit: bool = True) -> dict:
    """A 3-component PCA of the (D, H, W) features fitted on the ``mask`` cells (all when None):
    ``dict(mean (D,), components (3, D), lo (3,), hi (3,), unit)``; lo / hi are the range of
    the fitted cells along each component. Hand-written (an exact thin SVD in torch) rather than
    sklearn, which the project does not otherwise need."""
    feats = torch.as_tensor(to_numpy(features), dtype=torch.float64)
    if unit:
        feats = _unit_cells(feats)
    d = feats.shape[0]
    x = feats.reshape(d, -1).T  # (HW, D)
    sel = torch.ones(x.shape[0], dtype=torch.bool) if mask is None else \
        torch.as_tensor(to_numpy(mask).reshape(-1).astype(bool))
    if not bool(sel.any()):
        sel = torch.ones(x.shape[0], dtype=torch.bool)
    fit = x[sel]
    mean = fit.mean(0)
    _, _, v = torch.linalg.svd(fit - mean, full_matrices=False)
    comps = torch.zeros(3, d, dtype=torch.float64)
    k = min(3, v.shape[0])
    comps[:k] = v[:k]
    proj = (fit - mean) @ comps.T
    return dict(mean=mean, components=comps, lo=proj.min(0).values, hi=proj.max(0).values,
                unit=unit)


def pca_rgb(features, mask=None, basis: Optional[dict] = None, unit: bool = False) -> np.ndarray:
    """(D, H, W) features -> (H, W, 3) uint8: the first 3 principal components, each min-max
    scaled to 0..255.

    Without ``basis`` the PCA is fitted here (on the ``mask`` cells when given, e.g. to ignore
    background; ``unit`` normalises every cell first). With a ``basis`` from :func:`pca_basis`
    (e.g. fitted on the teacher targets) the features are projected on it and scaled by its
    range, so two maps drawn with one basis have comparable colours.
    """
    if basis is None:
        basis = pca_basis(features, mask, unit)
    feats = torch.as_tensor(to_numpy(features), dtype=torch.float64)
    if basis['unit']:
        feats = _unit_cells(feats)
    d, h, w = feats.shape
    proj = (feats.reshape(d, -1).T - basis['mean']) @ basis['components'].T  # (HW, 3)
    span = basis['hi'] - basis['lo']
    # a component without spread (fewer than 4 distinct fitted vectors) is rounding noise: grey
    flat = span <= 1e-6 * span.max().clamp_min(1e-12)
    rgb = ((proj - basis['lo']) / torch.where(flat, torch.ones_like(span), span)).clamp(0, 1)
    rgb[:, flat] = 0.5
    rgb = rgb.numpy()
    return (rgb.reshape(h, w, 3) * 255).round().astype(np.uint8)


def semantic_target_map(data_sample):
    """The teacher target of a data sample packed with the semantic-GT transform:
    ``((D, H, W) float32 map = table[index], (H, W) int64 index, (H, W) bool ignore)``, or None
    when the sample has no ``gt_semantic_index`` / ``gt_semantic_table``."""
    if data_sample is None or 'gt_semantic_index' not in data_sample or \
            'gt_semantic_table' not in data_sample:
        return None
    index = to_numpy(data_sample.gt_semantic_index).astype(np.int64)
    table = to_numpy(data_sample.gt_semantic_table).astype(np.float32)
    ignore = to_numpy(data_sample.gt_semantic_ignore).astype(bool) \
        if 'gt_semantic_ignore' in data_sample else np.zeros(index.shape, bool)
    return np.moveaxis(table[index], -1, 0), index, ignore


def cosine_similarity_cells(features, other) -> np.ndarray:
    """Two (D, H, W) maps -> (H, W) cosine similarity of every cell (0 where either is zero)."""
    a = torch.as_tensor(to_numpy(features), dtype=torch.float32)
    b = torch.as_tensor(to_numpy(other), dtype=torch.float32)
    if a.shape != b.shape:
        raise ValueError(f'feature maps differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}')
    return torch.nn.functional.cosine_similarity(a, b, dim=0, eps=1e-12).numpy()


def cosine_similarity_map(features, text_embedding) -> np.ndarray:
    """(D, H, W) features and a (D,) embedding -> (H, W) cosine similarity in [-1, 1]."""
    feats = torch.as_tensor(to_numpy(features), dtype=torch.float32)
    emb = torch.as_tensor(to_numpy(text_embedding), dtype=torch.float32).reshape(-1, 1, 1)
    if emb.shape[0] != feats.shape[0]:
        raise ValueError(f'text embedding width {emb.shape[0]} != feature width '
                         f'{feats.shape[0]} (the semantic head and the teacher must match)')
    return torch.nn.functional.cosine_similarity(feats, emb.expand_as(feats), dim=0).numpy()


OFF_CELL_GREY = (60, 60, 60)  # similarity heatmaps: cells outside the predicted vehicles


def predicted_vehicle_cells(data_sample) -> Optional[np.ndarray]:
    """(H, W) bool: the present frame's predicted vehicle cells (``pred_segmentation`` > 0),
    or None when the sample has no prediction."""
    if 'pred_segmentation' not in data_sample:
        return None
    seg = to_numpy(data_sample.get('pred_segmentation')).astype(np.int64)
    if seg.ndim == 3:
        frames = list(data_sample.metainfo.get('output_frames') or [0])
        seg = seg[frames.index(0) if 0 in frames else 0]
    return seg > 0


def similarity_picture(sim: np.ndarray, lo: float, hi: float,
                       cells: Optional[np.ndarray] = None) -> np.ndarray:
    """(H, W) cosine similarity -> RGB heatmap in [lo, hi]; outside ``cells`` (bool (H, W))
    dark grey."""
    pic = heatmap(sim, lo, hi)
    if cells is not None:
        pic[~cells] = OFF_CELL_GREY
    return pic
