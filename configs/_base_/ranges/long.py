# Long range: ±50 m at 0.5 m, 200 x 200 cells. The two facts of a range, set once; every
# `bev_grid=None` / `nms_kernel=None` of the dataset and model bases is filled from them
# (tgrip/utils/grid_refs.py), so a config picks its range by listing this file in _base_.
bev_grid = dict(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5))
nms_kernel = 5  # centre-NMS window (cells) of the post-processing at this range (the authors')
