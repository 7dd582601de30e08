"""FiniteOptimWrapper / FiniteAmpOptimWrapper on a real parameter: a non-finite loss or gradient
never reaches the weights; 'skip' is bounded; the AMP grad scaler's own skips are normal."""
import pytest
import torch

from tgrip.engine.optimizers import (FiniteAmpOptimWrapper, FiniteOptimWrapper,
                                     NonFiniteTrainingError)
from tgrip.models.tgrip import LOSS_TERMS_ATTR


def wrapper(cls=FiniteOptimWrapper, **kwargs):
    w = torch.nn.Parameter(torch.ones(3))
    return w, cls(optimizer=torch.optim.SGD([w], lr=0.1), **kwargs)


def nan_loss(w):
    loss = (w * float('nan')).sum()
    setattr(loss, LOSS_TERMS_ATTR, {'loss_seg': loss.detach(), 'loss_flow': w.sum().detach()})
    return loss


def nan_grad_loss(w):
    """Finite loss (0), infinite gradient (d sqrt(x) / dx at 0)."""
    return torch.sqrt(w - w.detach()).sum()


def test_finite_steps_update_the_weights():
    w, opt = wrapper()
    opt.update_params((w ** 2).sum())
    assert torch.allclose(w.detach(), torch.full((3, ), 0.8))


def test_non_finite_loss_stops_naming_the_terms_and_leaves_the_weights():
    w, opt = wrapper()
    with pytest.raises(NonFiniteTrainingError, match=r'non-finite terms: loss_seg\)') as err:
        opt.update_params(nan_loss(w))
    assert 'loss_flow' not in str(err.value) and 'iteration 1' in str(err.value)
    assert torch.equal(w.detach(), torch.ones(3))


def test_non_finite_gradient_stops():
    w, opt = wrapper()
    with pytest.raises(NonFiniteTrainingError, match='gradient norm is non-finite'):
        opt.update_params(nan_grad_loss(w))
    assert torch.equal(w.detach(), torch.ones(3))


def test_skip_mode_is_bounded_and_recovers():
    w, opt = wrapper(non_finite='skip', max_skips=3)
    opt.update_params(nan_loss(w))
    opt.update_params(nan_grad_loss(w))
    assert torch.equal(w.detach(), torch.ones(3))
    assert w.grad is None or not w.grad.any()
    assert (opt.skipped_in_a_row, opt.skipped_total) == (2, 2)
    opt.update_params((w ** 2).sum())  # a good step resets the run of skips
    assert opt.skipped_in_a_row == 0 and not torch.equal(w.detach(), torch.ones(3))
    for _ in range(2):
        opt.update_params(nan_loss(w))
    with pytest.raises(NonFiniteTrainingError, match=r'3 such steps in a row'):
        opt.update_params(nan_loss(w))


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match='non_finite'):
        wrapper(non_finite='ignore')
    with pytest.raises(ValueError, match='max_skips'):
        wrapper(max_skips=0)


def test_amp_scaler_skips_are_normal_until_max_skips(monkeypatch):
    import mmengine.optim.optimizer.amp_optimizer_wrapper as amp_module
    monkeypatch.setattr(amp_module, 'is_cuda_available', lambda: True)  # CPU scaler below
    w, opt = wrapper(FiniteAmpOptimWrapper, max_skips=3)
    opt.loss_scaler = torch.amp.GradScaler('cpu', init_scale=2.0 ** 8)
    opt.update_params(nan_grad_loss(w))  # the scaler skips and halves its scale: no error
    opt.update_params(nan_grad_loss(w))
    assert torch.equal(w.detach(), torch.ones(3)) and opt.loss_scaler.get_scale() == 2.0 ** 6
    opt.update_params((w ** 2).sum())
    assert opt.skipped_in_a_row == 0 and not torch.equal(w.detach(), torch.ones(3))
    for _ in range(2):
        opt.update_params(nan_grad_loss(w))
    with pytest.raises(NonFiniteTrainingError, match='grad scaler skipped 3 steps in a row'):
        opt.update_params(nan_grad_loss(w))
    with pytest.raises(NonFiniteTrainingError, match='non-finite terms: loss_seg'):
        opt.update_params(nan_loss(w))  # a NaN loss is not the scaler's to absorb
