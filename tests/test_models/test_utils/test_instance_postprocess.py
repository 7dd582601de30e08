"""Post-processing (centre NMS, nearest-centre grouping, flow warping) on hand-made outputs."""
import pytest
import torch

from tgrip.models.utils import (centre_heatmap, find_instance_centres, group_pixels,
                                nms_kernel_from_extent, predict_instances, warp_instance_ids)

T = 6
FG, BG = torch.tensor([-4.0, 4.0]), torch.tensor([4.0, -4.0])  # logits; P(vehicle) ~ 0.9997


def outputs(h, w):
    """All-background logits, zero flow, zero centerness."""
    seg = BG.view(1, 1, 2, 1, 1).repeat(1, T, 1, h, w)
    return seg, torch.zeros(1, T, 2, h, w), torch.zeros(1, T, 1, h, w)


def paint(seg, frame, rows, cols):
    seg[0, frame, :, rows, cols] = FG.view(2, 1, 1)


def test_nms_suppresses_non_maximum_neighbour_and_keeps_ties():
    heat = torch.zeros(1, 7, 7)
    heat[0, 2, 2] = 0.9
    heat[0, 2, 3] = 0.8  # neighbour, lower -> suppressed
    heat[0, 5, 5] = 0.5  # far peak, kept
    heat[0, 0, 6] = 0.05  # below the threshold 0.1
    centres = find_instance_centres(heat, conf_threshold=0.1, nms_kernel=3)
    assert centres[0].tolist() == [[2, 2], [5, 5]]
    heat[0, 2, 3] = 0.9  # plateau: both equal their window maximum -> both survive
    assert find_instance_centres(heat, 0.1, 3)[0].tolist() == [[2, 2], [2, 3], [5, 5]]


def test_max_centres_order():
    heat = torch.zeros(1, 1, 9)
    heat[0, 0, 0::4] = torch.tensor([0.3, 0.9, 0.6])  # peaks at columns 0, 4, 8
    # score: keep 0.9 (col 4) and 0.6 (col 8), returned in raster order
    assert find_instance_centres(heat, 0.1, 3, 2, 'score')[0].tolist() == [[0, 4], [0, 8]]
    # raster (authors' truncation): first two in raster order
    assert find_instance_centres(heat, 0.1, 3, 2, 'raster')[0].tolist() == [[0, 0], [0, 4]]
    # tie at the cut: equal scores -> the lower raster index wins
    heat[0, 0, 0::4] = torch.tensor([0.5, 0.9, 0.5])
    assert find_instance_centres(heat, 0.1, 3, 2, 'score')[0].tolist() == [[0, 0], [0, 4]]


def test_nms_kernel_from_extent():
    assert nms_kernel_from_extent(50) == 7 and nms_kernel_from_extent(15) == 23


def two_close_objects(h=10, w=12):
    """Objects A (cols 3..5) and B (cols 6..8), rows 4..6, centres (5, 4) and (5, 7): 3 apart."""
    seg, flow, ctr = outputs(h, w)
    rr, cc = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing='ij')
    gauss_a = torch.exp(-((rr - 5)**2 + (cc - 4)**2) / 2)
    gauss_b = 0.9 * torch.exp(-((rr - 5)**2 + (cc - 7)**2) / 2)  # B's peak slightly lower
    for i in range(T):
        paint(seg, i, slice(4, 7), slice(3, 9))
        ctr[0, i, 0] = torch.maximum(gauss_a, gauss_b)
    return seg, flow, ctr


def test_two_close_instances_separate_with_kernel_5_merged_with_7():
    seg, flow, ctr = two_close_objects()
    ids = predict_instances(seg, flow, ctr, nms_kernel=5)
    # kernel 5 (radius 2): A's and B's peaks are 3 apart, both survive; zero flow -> each cell
    # takes its nearest centre: cols 3..5 -> A (id 1, first in raster order), cols 6..8 -> B
    assert ids.shape == (1, T, 10, 12) and ids.dtype == torch.int64
    assert (ids[0, 0] == 0).all()  # frame 0 (t = -1) is blank
    for i in range(1, T):
        assert (ids[0, i, 4:7, 3:6] == 1).all() and (ids[0, i, 4:7, 6:9] == 2).all()
        assert ids[0, i].count_nonzero() == 18
    # kernel 7 (radius 3): B's window contains A's higher peak -> one centre, one merged id
    merged = predict_instances(seg, flow, ctr, nms_kernel=7)
    assert set(merged[0, 1].unique().tolist()) == {0, 1}
    # PowerBEV's automatic kernel for +-50 m is 7 as well
    auto = predict_instances(seg, flow, ctr, nms_kernel=None, spatial_extent=50.0)
    assert torch.equal(auto, merged)


def moving_scene():
    """A 2x2 object moving 2 columns/frame (rows 3..4, cols 1+2i..2+2i) + a static 2x2 object."""
    h, w = 8, 16
    seg, flow, ctr = outputs(h, w)
    for i in range(T):
        c = 1 + 2 * i
        paint(seg, i, slice(3, 5), slice(c, c + 2))
        flow[0, i, 0, 3:5, c:c + 2] = -2.0 if i > 0 else 0.0  # Δcol back to the previous frame
        paint(seg, i, slice(6, 8), slice(12, 14))  # static: zero flow
    ctr[0, 0, 0, 3, 1] = 1.0  # centres at t = -1
    ctr[0, 0, 0, 6, 12] = 1.0
    return seg, flow, ctr


def test_flow_moves_ids_over_the_future():
    seg, flow, ctr = moving_scene()
    ids = predict_instances(seg, flow, ctr)
    assert (ids[0, 0] == 0).all()
    for i in range(1, T):
        c = 1 + 2 * i
        assert (ids[0, i, 3:5, c:c + 2] == 1).all(), i  # the mover keeps id 1 over t = 0..4
        assert (ids[0, i, 6:8, 12:14] == 2).all(), i
        assert ids[0, i].count_nonzero() == 8
    # without flow the mover (2 wide, 2 cells/frame) has no overlap with its previous position
    still = predict_instances(seg, torch.zeros_like(flow), ctr)
    assert (still[0, 2, 3:5] == 0).all() and (still[0, 2, 6:8, 12:14] == 2).all()


def test_no_id_for_objects_born_after_present():
    seg, flow, ctr = moving_scene()
    for i in range(3, T):
        paint(seg, i, slice(0, 2), slice(6, 8))  # appears at frame 3 (t = 2)
    ids = predict_instances(seg, flow, ctr)
    for i in range(3, T):
        assert (ids[0, i, 0:2, 6:8] == 0).all()


def test_batch_of_two_is_independent():
    a = two_close_objects(8, 16)  # same 8 x 16 grid as the moving scene
    b = moving_scene()
    batch = tuple(torch.cat([x, y]) for x, y in zip(a, b))
    out = predict_instances(*batch)
    assert torch.equal(out[0:1], predict_instances(*a))
    assert torch.equal(out[1:2], predict_instances(*b))
    assert out[0, 1].max() == 2 and out[1, 1].max() == 2


def test_centre_modes():
    h, w = 5, 5
    seg, flow, ctr = outputs(h, w)
    paint(seg, 0, slice(0, 5), slice(0, 5))
    paint(seg, 1, slice(0, 5), slice(0, 5))
    seg[0, 0, 1, 0, 0] = 5.0  # highest vehicle probability at (0, 0)
    ctr[0, 0, 0, 4, 4] = 1.0  # centerness peak at (4, 4)
    # kernel 9 covers the whole 5 x 5 grid: exactly one centre, at the heat maximum
    for mode in ('prob', 'centerness', 'prob+centerness'):
        ids = predict_instances(seg, flow, ctr, nms_kernel=9, centre_mode=mode)
        assert set(ids[0, 1].unique().tolist()) == {1}
    # probability only (PowerBEV) peaks at (0, 0); centerness and TGRIP's sum at (4, 4)
    for mode, expected in (('prob', [0, 0]), ('centerness', [4, 4]), ('prob+centerness', [4, 4])):
        heat = centre_heatmap(seg, ctr, mode)
        assert find_instance_centres(heat, 0.1, 9)[0].tolist() == [expected]
    with pytest.raises(ValueError):
        predict_instances(seg, flow, None, centre_mode='centerness')


def test_grouping_uses_flow_and_relabels_consecutively():
    fg = torch.zeros(1, 1, 7, dtype=torch.bool)
    fg[0, 0, 2:5] = True
    flow = torch.zeros(1, 2, 1, 7)
    flow[0, 0, 0, 4] = 2.0  # cell (0, 4) points to (0, 6), closer to the last centre
    centres = [torch.tensor([[0, 0], [0, 3], [0, 6]])]
    ids = group_pixels(centres, flow, fg)
    # cells 2, 3 -> centre 2 (col 3); cell 4 -> centre 3; centre 1 wins nothing ->
    # consecutive ids: centre 2 -> 1, centre 3 -> 2
    assert ids[0, 0].tolist() == [0, 0, 1, 1, 2, 0, 0]
    # tie: cell at col 1.5 between centres 0 and 3 -> the lower centre number
    flow[0, 0, 0, 2] = -0.5
    assert group_pixels(centres, flow, fg)[0, 0, 2].item() == 1


def test_warp_nearest_and_outside_grid():
    ids = torch.tensor([[[1, 2, 3, 4]]])
    flow = torch.zeros(1, 2, 1, 4)
    flow[0, 0, 0] = torch.tensor([1.4, 0.6, -5.0, 255.0])  # 255 = ignore -> treated as 0
    # col 0 + 1.4 -> 1 (id 2); col 1 + 0.6 -> 2 (id 3); col 2 - 5 -> outside (0); col 3 stays
    assert warp_instance_ids(ids, flow)[0, 0].tolist() == [2, 3, 0, 4]
    # agrees with grid_sample(nearest, align_corners=True, zeros) away from half-cell ties
    flow = torch.tensor([0.3, -0.7, 1.2, -2.9]).view(1, 1, 1, 4).repeat(1, 2, 1, 1)
    flow[:, 1] = 0
    x = torch.arange(4.0) + flow[0, 0, 0]
    grid = torch.stack([x / 3 * 2 - 1, torch.zeros(4)], -1).view(1, 1, 4, 2)
    ref = torch.nn.functional.grid_sample(ids[None].float(), grid, mode='nearest',
                                          align_corners=True)
    assert warp_instance_ids(ids, flow)[0, 0].tolist() == ref.view(-1).long().tolist()


def test_no_centre_gives_no_ids():
    seg, flow, ctr = outputs(4, 4)
    paint(seg, 1, slice(0, 2), slice(0, 2))  # foreground at t = 0 but nothing at t = -1
    # t = -1 all background (P(vehicle) ~ 3e-4 <= 0.1) and zero centerness -> no centre
    assert predict_instances(seg, flow, ctr).count_nonzero() == 0
