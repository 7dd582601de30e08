"""Camera -> BEV view transforms: the BEVFormer encoder and its parts (hand-written)."""
from .bev_deformable_self_attention import BEVDeformableSelfAttention
from .bevformer_encoder import BEVFormerEncoder
from .bevformer_layer import BEVFormerLayer
from .spatial_cross_attention import SpatialCrossAttention
from .temporal_self_attention import TemporalSelfAttention, bev_reference_points

__all__ = [
    'BEVDeformableSelfAttention', 'BEVFormerEncoder', 'BEVFormerLayer', 'TemporalSelfAttention', 'SpatialCrossAttention',
    'bev_reference_points'
]
