"""BEV -> BEV refinement between the view transform and the temporal module."""
from .bev_res_block import BEVResBlock
from .bev_res_unet import BEVResUNet

__all__ = ['BEVResBlock', 'BEVResUNet']
