"""ParamwiseOneCycleLR: mmengine's OneCycle cycle, scaled per parameter group by its lr_mult."""
import pytest
import torch
from mmengine.optim import OneCycleLR, build_optim_wrapper

from tgrip.engine import ParamwiseOneCycleLR
from tgrip.utils import register_all_modules

register_all_modules()
CYCLE = dict(pct_start=0.05, div_factor=3.0, final_div_factor=20.0, anneal_strategy='linear')


def wrapper(model, lr_mult=None):
    cfg = dict(type='OptimWrapper', optimizer=dict(type='AdamW', lr=3e-4))
    if lr_mult:
        cfg['paramwise_cfg'] = dict(custom_keys={'head': dict(lr_mult=lr_mult)})
    return build_optim_wrapper(model, cfg)


def model():
    torch.manual_seed(0)
    return torch.nn.ModuleDict(dict(trunk=torch.nn.Linear(3, 3), head=torch.nn.Linear(3, 2)))


def lrs(optim):
    return [group['lr'] for group in optim.param_groups]


def test_groups_keep_their_lr_mult_through_the_cycle():
    ref_optim = wrapper(model())
    ref = OneCycleLR(ref_optim, eta_max=3e-4, total_steps=40, **CYCLE)
    optim = wrapper(model(), lr_mult=10.0)
    sched = ParamwiseOneCycleLR.build_iter_from_epoch(
        optim, eta_max=3e-4, begin=0, end=4, epoch_length=10, **CYCLE)
    # mmengine's own OneCycleLR with a number gives every group the same lr: the mult is lost
    lost = wrapper(model(), lr_mult=10.0)
    OneCycleLR(lost, eta_max=3e-4, total_steps=40, **CYCLE)
    assert len(set(lrs(lost))) == 1
    for _ in range(40):
        (base, ) = set(lrs(ref_optim))
        values = lrs(optim)
        # the trunk groups (and the wrapper's base-lr group) follow the plain cycle, the head
        # groups the same cycle x 10
        assert sorted({round(v / base, 6) for v in values}) == [1.0, 10.0]
        ref_optim.optimizer.step(), optim.optimizer.step()
        ref.step(), sched.step()
    assert min(lrs(optim)) == pytest.approx(3e-4 / 3 / 20)


def test_state_dict_round_trip_and_refusals():
    optim = wrapper(model(), lr_mult=10.0)
    sched = ParamwiseOneCycleLR(optim, eta_max=3e-4, total_steps=40, **CYCLE)
    for _ in range(7):
        optim.optimizer.step()
        sched.step()
    state = sched.state_dict()
    again = wrapper(model(), lr_mult=10.0)
    resumed = ParamwiseOneCycleLR(again, eta_max=3e-4, total_steps=40, **CYCLE)
    resumed.load_state_dict(state)
    again.load_state_dict(optim.state_dict())
    for _ in range(5):
        optim.optimizer.step(), again.optimizer.step()
        sched.step(), resumed.step()
        assert lrs(optim) == lrs(again)
    with pytest.raises(TypeError, match='one number'):
        ParamwiseOneCycleLR(wrapper(model()), eta_max=[3e-4, 3e-4], total_steps=40)
