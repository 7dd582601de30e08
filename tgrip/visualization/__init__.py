"""Pictures: BEV drawing helpers, the registered :class:`BEVInstanceVisualizer`."""
from .bev_visualizer import (EGO_SIZE, BEVInstanceVisualizer, cosine_similarity_map,
                             ego_box_pixels, pca_basis, pca_rgb, render_camera_strip,
                             render_instance_future, semantic_target_map, write_gif)

__all__ = ['BEVInstanceVisualizer', 'render_instance_future', 'render_camera_strip', 'pca_rgb',
           'pca_basis', 'semantic_target_map',
           'cosine_similarity_map', 'ego_box_pixels', 'write_gif', 'EGO_SIZE']
