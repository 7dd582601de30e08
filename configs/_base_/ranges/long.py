# Long range, 200 x 200 cells: fills every `bev_grid=None` / `nms_kernel=None` of the bases.
bev_grid = dict(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5))
nms_kernel = 5  # centre-NMS window in cells
