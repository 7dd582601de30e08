"""Facts of the nuScenes format that several steps rely on (pure Python, no imports).

- ``VEHICLE_CATEGORIES``: the 10 nuScenes categories whose name contains "vehicle" (the
  authors' substring filter); the BEV targets draw them and the teacher pass encodes them.
- ``CAM_ORDER``: the 6 cameras in the order the info files store and the loader stacks them
  (front-left to back-right around the car, as mmdet3d's nuScenes infos).
"""
__all__ = ['VEHICLE_CATEGORIES', 'CAM_ORDER']

VEHICLE_CATEGORIES = (
    'vehicle.bicycle', 'vehicle.bus.bendy', 'vehicle.bus.rigid', 'vehicle.car',
    'vehicle.construction', 'vehicle.emergency.ambulance', 'vehicle.emergency.police',
    'vehicle.motorcycle', 'vehicle.trailer', 'vehicle.truck')
CAM_ORDER = ('CAM_FRONT_LEFT', 'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_BACK_LEFT', 'CAM_BACK',
             'CAM_BACK_RIGHT')
