# Short range: ±15 m at 0.15 m (still 200 x 200 cells). The grid and the centre-NMS window
# change; the transforms read the grid from the dataset items, BEVRigidAug scales its
# translations with the extent.
_base_ = ['./nus_bev_long.py']
bev_grid = dict(xbound=(-15.0, 15.0, 0.15), ybound=(-15.0, 15.0, 0.15))
nms_kernel = 13  # the authors' short-range value
train_dataloader = dict(dataset=dict(bev_grid=bev_grid))
val_dataloader = dict(dataset=dict(bev_grid=bev_grid))
test_dataloader = val_dataloader
