# Short range, 200 x 200 cells (as ./long.py).
bev_grid = dict(xbound=(-15.0, 15.0, 0.15), ybound=(-15.0, 15.0, 0.15))
nms_kernel = 13
