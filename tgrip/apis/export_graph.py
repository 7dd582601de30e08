"""The exported parts of a TGRIP inference network as modules with tensor-only signatures."""
from typing import List, Sequence, Tuple

from torch import Tensor, nn

__all__ = ['ExportGraph', 'GRAPH_PARTS', 'POSE_INPUTS', 'PAIRS_OUTPUT']

# what one exported graph computes (``tools/deployment/export_onnx.py --split``)
GRAPH_PARTS = ('full', 'image_encoder', 'bev')
# the calibration / ego-motion inputs of the full and the BEV graph, in graph-input order
POSE_INPUTS = ('cam2img', 'cam2ego', 'ego2present', 'ego_prev2cur', 'bev_aug')
# the extra output of graphs with a packed camera plan: (B, T_in) visible (camera, query) pairs
PAIRS_OUTPUT = 'camera_pairs'


class ExportGraph(nn.Module):
    """One exportable part of a built TGRIP model (no semantic head), positional tensors in and
    a tuple of tensors out, as ``torch.onnx.export`` wants.

    Parts (B = 1 in the exported graphs; T_in input frames, N cameras, L image levels):

    - ``'full'``: ``imgs`` (B, T_in, N, 3, H, W) normalised, ``cam2img`` (B, T_in, N, 3, 3),
      ``cam2ego`` (B, T_in, N, 4, 4), ``ego2present`` (B, T_in, 4, 4), ``ego_prev2cur``
      (B, T_in, 4, 4), ``bev_aug`` (B, 4, 4) -> the head outputs in ``output_names`` order
      (``segmentation`` (B, T_out, 2, bev_h, bev_w), ``flow``, ``centerness``, [``offsets``]);
      ``TGRIP._forward`` without the semantic head.
    - ``'image_encoder'``: ``imgs`` (B, 1, N, 3, H, W) of one frame -> L levels
      (B, 1, N, C, H_l, W_l) (``TGRIP.extract_img_feats``).
    - ``'bev'``: L levels (B, T_in, N, C, H_l, W_l) of the window and the pose inputs of
      ``'full'`` -> the head outputs (:func:`tgrip.apis.forward_from_img_feats`).

    With the spatial cross-attention's packed camera plan, ``'full'`` and ``'bev'`` end with one
    more output, ``camera_pairs`` (B, T_in) int64: each frame's visible (camera, query) pairs,
    which the runtime checks against the plan's slots (more would have dropped queries).

    Args:
        model (TGRIP): built in eval mode, ideally with the export modes of
            :func:`tgrip.apis.onnx_export.export_model_cfg`.
        part (str): one of :data:`GRAPH_PARTS`.
        img_shape (tuple[int, int]): (H, W) of the network images (fixed in the graph).
        output_names (sequence[str]): head outputs in graph-output order (``'full'`` / ``'bev'``).
    """

    def __init__(self, model: nn.Module, part: str, img_shape: Sequence[int],
                 output_names: Sequence[str] = ()):
        super().__init__()
        if part not in GRAPH_PARTS:
            raise ValueError(f'ExportGraph: part must be one of {GRAPH_PARTS}, got {part!r}')
        self.model = model
        self.part = part
        self.img_shape = tuple(int(s) for s in img_shape)
        self.output_names = list(output_names)
        encoder = getattr(model, 'bev_encoder', None)
        slots = getattr(encoder, 'packed_slots', None)
        self.with_pairs = part != 'image_encoder' and slots is not None and \
            slots(1) is not None

    def _poses(self, tensors: Sequence[Tensor]) -> dict:
        return dict(zip(POSE_INPUTS, tensors))

    def _heads(self, outputs: dict) -> Tuple[Tensor, ...]:
        return tuple(outputs[name] for name in self.output_names)

    def forward(self, *tensors: Tensor) -> Tuple[Tensor, ...]:
        """Positional inputs as listed in the class docstring; returns a tuple."""
        from .streaming_predictor import forward_from_img_feats
        model = self.model
        if self.part == 'image_encoder':
            (imgs, ) = tensors
            levels: List[Tensor] = model.extract_img_feats(imgs)
            return tuple(levels)
        if self.part == 'full':
            imgs, poses = tensors[0], self._poses(tensors[1:])
            levels = model.extract_img_feats(imgs)
        else:
            num_levels = len(tensors) - len(POSE_INPUTS)
            levels, poses = list(tensors[:num_levels]), self._poses(tensors[num_levels:])
        heads = self._heads(forward_from_img_feats(model, levels, poses, self.img_shape))
        if not self.with_pairs:
            return heads
        pairs = model.bev_encoder.camera_pairs(
            poses['cam2img'], poses['cam2ego'], poses['ego2present'], poses['bev_aug'],
            self.img_shape, levels[0].shape[-2:])
        return (*heads, pairs)
