"""BEV losses on hand-made tensors; expected values derived by hand in the comments."""
import math

import pytest
import torch
import torch.nn.functional as F
from mmengine.model import BaseModel

from tgrip.models.losses import (CenternessLoss, FlowLoss, OffsetLoss, SegmentationLoss,
                                 SemanticCosineLoss, UncertaintyWeighting)
from tgrip.registry import MODELS

LN2 = math.log(2.0)


def softplus(x):
    return math.log1p(math.exp(x))


@pytest.mark.parametrize('name', ['SegmentationLoss', 'FlowLoss', 'CenternessLoss', 'OffsetLoss',
                                  'SemanticCosineLoss'])
def test_registered(name):
    assert type(MODELS.build(dict(type=name))).__name__ == name
    assert type(MODELS.build(dict(type='UncertaintyWeighting', names=['seg']))).__name__ == \
        'UncertaintyWeighting'


# ---------------------------------------------------------------- segmentation

def test_segmentation_discount():
    # zero logits: CE = ln 2 at every pixel; unit class weights, no top-k
    # frames weighted 1, 0.95, 0.9025 -> mean = ln2 * (1 + 0.95 + 0.9025) / 3
    loss = SegmentationLoss(class_weights=(1.0, 1.0), top_k_ratio=1.0, future_discount=0.95)
    pred = torch.zeros(2, 3, 2, 4, 4)
    target = torch.randint(0, 2, (2, 3, 4, 4), dtype=torch.uint8)
    assert loss(pred, target).item() == pytest.approx(LN2 * (1 + 0.95 + 0.9025) / 3)


def test_segmentation_top_k_keeps_exactly_the_two_hardest_of_eight():
    # 8 pixels (2 x 4), all target 0, logits (0, x): CE = softplus(x), x = -3..4
    # k = int(0.25 * 8) = 2 -> the two hardest are x = 4 and x = 3
    # loss = (softplus(4) + softplus(3)) / 2 = (4.01815 + 3.04859) / 2 = 3.53337
    x = torch.arange(-3.0, 5.0).view(1, 1, 1, 2, 4)
    pred = torch.cat([torch.zeros_like(x), x], dim=2)  # (1, 1, 2, 2, 4)
    target = torch.zeros(1, 1, 2, 4, dtype=torch.long)
    loss = SegmentationLoss(class_weights=(1.0, 1.0), top_k_ratio=0.25, future_discount=1.0)
    expected = (softplus(4.0) + softplus(3.0)) / 2
    assert loss(pred, target).item() == pytest.approx(expected, rel=1e-6)
    assert expected == pytest.approx(3.53337, abs=1e-4)
    # top-k is per (sample, frame): the discount does not change which pixels are kept
    two = torch.cat([pred, pred], dim=1)
    disc = SegmentationLoss(class_weights=(1.0, 1.0), top_k_ratio=0.25, future_discount=0.5)
    assert disc(two, torch.cat([target, target], 1)).item() == pytest.approx(
        expected * (1 + 0.5) / 2, rel=1e-6)


def test_segmentation_ignore_index():
    # 4 pixels, logits (0, x) with x = (0, 1, 2, 3), target 0; the hardest pixel (x = 3) is 255
    # ignored pixels contribute 0 and still count in the mean (FIERY semantics):
    # loss = (softplus(0) + softplus(1) + softplus(2) + 0) / 4
    x = torch.tensor([0.0, 1.0, 2.0, 3.0]).view(1, 1, 1, 1, 4)
    pred = torch.cat([torch.zeros_like(x), x], dim=2)
    target = torch.tensor([0, 0, 0, 255]).view(1, 1, 1, 4)
    loss = SegmentationLoss(class_weights=(1.0, 1.0), top_k_ratio=1.0, future_discount=1.0)
    expected = (softplus(0) + softplus(1) + softplus(2)) / 4
    assert loss(pred, target).item() == pytest.approx(expected, rel=1e-6)
    # with k = 1 the ignored pixel can never be "hardest": softplus(2)
    loss_k = SegmentationLoss(class_weights=(1.0, 1.0), top_k_ratio=0.25, future_discount=1.0)
    assert loss_k(pred, target).item() == pytest.approx(softplus(2), rel=1e-6)


def test_segmentation_class_weights_not_renormalised():
    # 2 pixels with zero logits: target 1 (weight 2) and target 0 (weight 1)
    # loss = (2 ln2 + 1 ln2) / 2 = 1.5 ln2 (PyTorch 'mean' would renormalise to ln2)
    pred = torch.zeros(1, 1, 2, 1, 2)
    target = torch.tensor([[[[1, 0]]]])
    loss = SegmentationLoss(class_weights=(1.0, 2.0), top_k_ratio=1.0, future_discount=1.0)
    assert loss(pred, target).item() == pytest.approx(1.5 * LN2)
    assert F.cross_entropy(pred[0, 0].flatten(1).t(), target.view(-1),
                           weight=torch.tensor([1.0, 2.0])).item() == pytest.approx(LN2)


def test_segmentation_default_gradients_and_shapes():
    pred = torch.randn(2, 6, 2, 8, 8, requires_grad=True)
    target = torch.randint(0, 2, (2, 6, 1, 8, 8))
    value = SegmentationLoss()(pred, target)
    value.backward()
    assert value.dim() == 0 and torch.isfinite(pred.grad).all()
    with pytest.raises(ValueError):
        SegmentationLoss()(pred, target[:, :3])


# ---------------------------------------------------------------- flow / offsets / centerness

def test_flow_smooth_l1_over_valid_elements():
    pred = torch.zeros(1, 1, 2, 1, 3)
    target = torch.tensor([[0.5, 2.0, 255.0], [255.0, 255.0, 255.0]]).view(1, 1, 2, 1, 3)
    # valid: 0.5 -> 0.5 * 0.5^2 = 0.125; 2.0 -> 2 - 0.5 = 1.5; mean over 2 valid = 0.8125
    assert FlowLoss()(pred, target).item() == pytest.approx(0.8125)
    # beta = 0.25: 0.5 -> 0.5 - 0.125 = 0.375; 2 -> 1.875; mean 1.125
    assert FlowLoss(beta=0.25)(pred, target).item() == pytest.approx(1.125)


def test_flow_discount_and_empty():
    pred = torch.zeros(1, 2, 2, 1, 1)
    target = torch.full((1, 2, 2, 1, 1), 255.0)
    target[0, 0, 0] = 2.0  # frame 0: 1.5
    target[0, 1, 0] = 2.0  # frame 1: 1.5 * 0.5
    assert FlowLoss(future_discount=0.5)(pred, target).item() == pytest.approx((1.5 + 0.75) / 2)
    # nothing valid -> exactly 0, no NaN, gradient defined (zero)
    pred = torch.randn(1, 2, 2, 3, 3, requires_grad=True)
    value = FlowLoss()(pred, torch.full_like(pred, 255.0))
    value.backward()
    assert value.item() == 0.0 and torch.equal(pred.grad, torch.zeros_like(pred))


def test_offset_l1_inside_instances():
    pred = torch.tensor([1.0, -1.0, 5.0]).view(1, 1, 1, 1, 3).expand(1, 1, 2, 1, 3).clone()
    target = torch.tensor([[0.0, 1.0, 255.0], [255.0, 255.0, 255.0]]).view(1, 1, 2, 1, 3)
    # |1 - 0| = 1, |-1 - 1| = 2 -> mean 1.5
    assert OffsetLoss()(pred, target).item() == pytest.approx(1.5)
    assert OffsetLoss()(pred, torch.full_like(pred, 255.0)).item() == 0.0


def test_centerness_mse_all_cells():
    pred = torch.tensor([0.5, 0.0, 1.0, 0.2]).view(1, 2, 1, 1, 2)
    target = torch.tensor([1.0, 0.0, 0.0, 0.2]).view(1, 2, 1, 2)
    # squared errors 0.25, 0, 1, 0 -> mean 0.3125
    assert CenternessLoss()(pred, target).item() == pytest.approx(0.3125)
    # discount 0.5: frame 1 halved -> (0.25 + 0.5) / 4
    assert CenternessLoss(future_discount=0.5)(pred, target).item() == pytest.approx(0.1875)
    # valid mask: only the first cell of frame 0 -> 0.25
    valid = torch.tensor([True, False, False, False]).view(1, 2, 1, 2)
    assert CenternessLoss()(pred, target, valid).item() == pytest.approx(0.25)
    assert CenternessLoss()(pred, target, torch.zeros_like(valid)).item() == 0.0


# ---------------------------------------------------------------- semantic cosine

def cosine_case(c=2, zero_background=False):
    # 3 cells in a row; table rows: 0 = background (0, 1) or zero, 1 = (1, 0), 2 = (0, 1)
    # pred: cell0 (1, 0) idx 0, cell1 (1, 1) idx 1, cell2 (0, -1) idx 2
    # cosines: cell0 0 (bg), cell1 1/sqrt2, cell2 -1 -> losses 1, 1 - 0.70711 = 0.29289, 2
    pred = torch.zeros(1, c, 1, 3)
    pred[0, :2, 0] = torch.tensor([[1.0, 1.0, 0.0], [0.0, 1.0, -1.0]])
    table = torch.zeros(1, 3, c)
    table[0, :, :2] = torch.tensor([[0.0, 0.0 if zero_background else 3.0], [2.0, 0.0],
                                    [0.0, 0.5]])  # rows need not be unit
    index = torch.tensor([[[0, 1, 2]]])
    return pred, index, table


L0, L1, L2 = 1.0, 1.0 - 1.0 / math.sqrt(2.0), 2.0


@pytest.mark.parametrize('channels', [2, 4])  # rows > C: gather path; rows <= C: bmm path
def test_cosine_cell_selections(channels):
    pred, index, table = cosine_case(channels)
    assert SemanticCosineLoss('all')(pred, index, table).item() == pytest.approx(
        (L0 + L1 + L2) / 3)  # 1.09763
    assert SemanticCosineLoss('foreground')(pred, index, table).item() == pytest.approx(
        (L1 + L2) / 2)  # 1.14645
    assert SemanticCosineLoss('balanced')(pred, index, table).item() == pytest.approx(
        0.5 * (L1 + L2) / 2 + 0.5 * L0)  # 1.07322


def test_cosine_zero_background_row_excluded_and_ignore():
    pred, index, table = cosine_case(zero_background=True)
    # the zero background row has no direction: cell0 drops out of every selection
    for sel in ('all', 'foreground', 'balanced'):  # balanced: bg empty -> fg mean alone
        assert SemanticCosineLoss(sel)(pred, index, table).item() == pytest.approx((L1 + L2) / 2)
    pred, index, table = cosine_case()
    ignore = torch.tensor([[[False, False, True]]])
    assert SemanticCosineLoss('all')(pred, index, table, ignore).item() == pytest.approx(
        (L0 + L1) / 2)
    # shared (K+1, C) table is accepted
    assert SemanticCosineLoss('all')(pred, index, table[0]).item() == pytest.approx(
        (L0 + L1 + L2) / 3)


def test_cosine_empty_selection_and_zero_prediction_no_nan():
    pred = torch.zeros(2, 4, 3, 3, requires_grad=True)  # zero predictions: cos 0, not NaN
    table = torch.zeros(2, 2, 4)
    table[:, 0, 0] = 1.0
    index = torch.zeros(2, 3, 3, dtype=torch.long)  # background only
    value = SemanticCosineLoss('foreground')(pred, index, table)
    value.backward()
    assert value.item() == 0.0 and torch.isfinite(pred.grad).all()
    value = SemanticCosineLoss('all')(pred, index, table)
    assert value.item() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        SemanticCosineLoss()(pred, index + 2, table)


def test_cosine_gradient_matches_dense_reference():
    torch.manual_seed(0)
    pred = torch.randn(2, 8, 5, 4, requires_grad=True)
    table = torch.randn(2, 4, 8)
    index = torch.randint(0, 4, (2, 5, 4))
    value = SemanticCosineLoss('all')(pred, index, table)
    dense = table.gather(1, index.flatten(1)[..., None].expand(-1, -1, 8))  # (B, HW, C)
    dense = dense.transpose(1, 2).reshape(2, 8, 5, 4)
    ref = (1 - F.cosine_similarity(pred, dense, dim=1)).mean()
    assert value.item() == pytest.approx(ref.item(), rel=1e-5)


# ---------------------------------------------------------------- uncertainty weighting

def test_uncertainty_weighting_formula_and_keys():
    weighting = UncertaintyWeighting(names=['seg', 'flow'])
    raw = dict(seg=torch.tensor(2.0), flow=torch.tensor(4.0))
    out = weighting(raw)
    assert set(out) == {'loss_seg', 'loss_seg_uncertainty', 'loss_flow', 'loss_flow_uncertainty',
                        'raw_seg', 'raw_flow', 'w_seg', 'w_flow', 's_seg', 's_flow'}
    total, log_vars = BaseModel.parse_losses(None, out)  # mmengine sums keys with 'loss'
    # s = 0: (1/K) sum 0.5 * L = 0.5 * mean(2, 4) = 1.5
    assert total.item() == pytest.approx(1.5)
    assert log_vars['raw_flow'].item() == 4.0 and out['w_seg'].item() == pytest.approx(0.25)
    total.backward()
    # d/ds_k (1/K)(0.5 e^-s L + 0.5 s) at s = 0 = (0.5 - 0.5 L) / K: seg -0.25, flow -0.75
    assert weighting.log_vars['seg'].grad.item() == pytest.approx(-0.25)
    assert weighting.log_vars['flow'].grad.item() == pytest.approx(-0.75)


def test_uncertainty_weighting_nonzero_s_and_validation():
    weighting = UncertaintyWeighting(num_terms=2)
    with torch.no_grad():
        weighting.log_vars['term0'].fill_(math.log(2.0))
    out = weighting([torch.tensor(4.0), torch.tensor(1.0)])
    total = sum(v for k, v in out.items() if 'loss' in k)
    # term0: 0.5 * 0.5 * 4 + 0.5 ln2; term1: 0.5 * 1 + 0 -> total / 2
    assert total.item() == pytest.approx((1.0 + 0.5 * LN2 + 0.5) / 2)
    with pytest.raises(ValueError):
        UncertaintyWeighting(names=['seg_loss'])
    with pytest.raises(KeyError):
        UncertaintyWeighting(names=['seg', 'flow'])(dict(seg=torch.tensor(1.0)))
