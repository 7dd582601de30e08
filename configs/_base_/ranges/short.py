# Short range: ±15 m at 0.15 m, still 200 x 200 cells (see ./long.py for how a range is used).
# BEVRigidAug scales its translations with the extent.
bev_grid = dict(xbound=(-15.0, 15.0, 0.15), ybound=(-15.0, 15.0, 0.15))
nms_kernel = 13  # the authors' short-range centre-NMS window
