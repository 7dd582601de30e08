"""Small tensor helpers of the model: torch twins of numpy geometry the model needs, target
stacking for the heads' losses, the post-processing of ``predict`` (outputs -> instance ids) and
the check of the detector's ``test_cfg``."""
from .egomotion import ego_motion_vectors, mat_to_pose_vec
from .instance_postprocess import (centre_heatmap, find_instance_centres, group_pixels,
                                   nms_kernel_from_extent, predict_instances, warp_instance_ids)
from .sample_targets import check_target_keys, stack_target
from .inference_cfg import MOVED_TEST_CFG_KEYS, check_test_cfg

__all__ = [
    'mat_to_pose_vec', 'ego_motion_vectors', 'check_target_keys', 'stack_target',
    'nms_kernel_from_extent', 'centre_heatmap', 'find_instance_centres', 'group_pixels',
    'warp_instance_ids', 'predict_instances', 'check_test_cfg', 'MOVED_TEST_CFG_KEYS'
]
