"""The exportable forms chosen by constructor arguments compute what the eager defaults do: the
dense camera plan of the spatial cross-attention, the closed-form rigid inverse of the BEV
encoder's projection, grid_sample deformable sampling; bad mode names are refused."""
import math

import pytest
import torch

from tgrip.models.bev_encoders import BEVFormerEncoder, SpatialCrossAttention
from tgrip.models.bev_encoders.bevformer_encoder import rigid_inverse
from tgrip.models.layers import MSDeformAttn

GRID = dict(xbound=(-8.0, 8.0, 1.0), ybound=(-8.0, 8.0, 1.0))


def rigid(yaw, trans, pitch=0.0):
    """A float32 rigid 4x4 (built in float64: the rotation then is orthonormal to rounding)."""
    cz, sz, cy, sy = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    rz = torch.tensor([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    ry = torch.tensor([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]], dtype=torch.float64)
    mat = torch.eye(4, dtype=torch.float64)
    mat[:3, :3] = rz @ ry
    mat[:3, 3] = torch.tensor(trans, dtype=torch.float64)
    return mat.float()


def ring(num_cams=6, frames=2):
    """cam2img (1, T, N, 3, 3), cam2ego (1, T, N, 4, 4), ego2present (1, T, 4, 4)."""
    base = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cam2ego = torch.eye(4).repeat(1, frames, num_cams, 1, 1)
    for n in range(num_cams):
        yaw = 2 * math.pi * n / num_cams
        cam2ego[:, :, n] = rigid(yaw, [0.5, 0.2 * n, 1.6], 0.05) @ torch.block_diag(base,
                                                                                   torch.eye(1))
    cam2img = torch.tensor([[20.0, 0.0, 15.5], [0.0, 20.0, 7.5], [0.0, 0.0, 1.0]])
    ego2present = torch.stack([rigid(0.1 * (t - frames + 1), [2.0 * (t - frames + 1), 0.3, 0])
                               for t in range(frames)])[None]
    return cam2img.expand(1, frames, num_cams, 3, 3), cam2ego, ego2present


def test_rigid_inverse_equals_the_matrix_inverse():
    mats = torch.stack([rigid(0.3 * k, [k, -2.0 * k, 0.5], 0.1 * k) for k in range(5)])
    torch.testing.assert_close(rigid_inverse(mats), torch.linalg.inv(mats), atol=1e-6, rtol=0)
    assert rigid_inverse(mats.float()).dtype == torch.float32


@pytest.mark.parametrize('aug_order', ['present_first', 'after_ego'])
def test_rigid_projection_equals_solve(aug_order):
    cam2img, cam2ego, ego2present = ring()
    bev_aug = rigid(0.2, [1.0, -0.5, 0.0])[None]
    out = {}
    for mode in ('solve', 'rigid'):
        enc = BEVFormerEncoder(GRID, embed_dims=8, num_layers=1, ffn_dims=8,
                               aug_order=aug_order, pose_inverse=mode)
        out[mode] = enc.project_pillars(cam2img, cam2ego, ego2present, bev_aug, (16, 32))
    both = out['rigid'][1] & out['solve'][1]  # valid anchors (the others are clamped far away)
    torch.testing.assert_close(out['rigid'][0][both], out['solve'][0][both], atol=1e-5, rtol=0)
    agree = (out['rigid'][1] == out['solve'][1]).float().mean()
    assert agree > 0.999 and 0.05 < out['solve'][1].float().mean() < 0.95
    with pytest.raises(ValueError, match='pose_inverse'):
        BEVFormerEncoder(GRID, embed_dims=8, num_layers=1, pose_inverse='lu')


@pytest.mark.parametrize('mask_invalid', [True, False])
def test_static_camera_plans_equal_the_sparse_plan(mask_invalid):
    """The packed and the dense plan (static shapes) give the sparse plan's output in float64,
    with the gather and with the grid_sample sampling (the packed grid_sample reads the cameras
    from one stacked map)."""
    cam2img, cam2ego, ego2present = ring(frames=1)
    enc = BEVFormerEncoder(GRID, embed_dims=8, num_layers=1, ffn_dims=8)
    ref, mask = enc.project_pillars(cam2img, cam2ego, ego2present, None, (16, 32))
    ref, mask = ref[:, 0], mask[:, 0]
    gen = torch.Generator().manual_seed(0)
    query = torch.randn(1, ref.shape[2], 8, generator=gen, dtype=torch.float64)
    value = torch.randn(1, 6, 4 * 8, 8, generator=gen, dtype=torch.float64)
    outs = {}
    for plan in ('sparse', 'packed', 'dense'):
        for impl in ('gather', 'grid_sample'):
            torch.manual_seed(1)
            sca = SpatialCrossAttention(embed_dims=8, num_heads=2, num_z_anchors=8,
                                        dropout=0.0, mask_invalid_points=mask_invalid,
                                        plan_mode=plan, impl=impl).double().eval()
            perturb = torch.Generator().manual_seed(5)  # the same weights for every form
            with torch.no_grad():
                for p in sca.parameters():
                    p.add_(0.3 * torch.randn(p.shape, generator=perturb, dtype=p.dtype))
                outs[plan, impl] = sca(query, value, [(4, 8)], ref, mask)
    for key, out in outs.items():
        torch.testing.assert_close(out, outs['sparse', 'gather'], atol=1e-10, rtol=0,
                                   msg=str(key))
    assert len(outs) == 6
    with pytest.raises(ValueError, match='plan_mode'):
        SpatialCrossAttention(embed_dims=8, num_heads=2, plan_mode='padded')
    with pytest.raises(ValueError, match='packed_pairs'):
        SpatialCrossAttention(embed_dims=8, num_heads=2, packed_pairs=0)


def test_packed_plan_keeps_every_visible_pair_in_order_and_refuses_an_overflow():
    cam2img, cam2ego, ego2present = ring(frames=1)
    enc = BEVFormerEncoder(GRID, embed_dims=8, num_layers=1, ffn_dims=8)
    ref, mask = enc.project_pillars(cam2img, cam2ego, ego2present, None, (16, 32))
    ref, mask = ref[:, 0], mask[:, 0]
    visible = mask.any(-1)[0]  # (N, Q)
    pairs = int(visible.sum())
    assert int(SpatialCrossAttention.pair_counts(mask)) == pairs
    plan = SpatialCrossAttention.packed_plan(ref, mask, pairs + 7)
    assert int(plan['ok'].sum()) == pairs and not plan['ok'][0, pairs:].any()
    cam, qry = visible.nonzero(as_tuple=True)  # (camera, query) order
    assert torch.equal(plan['camera_index'][0, :pairs], cam)
    assert torch.equal(plan['query_index'][0, :pairs], qry)
    torch.testing.assert_close(plan['ref'][0, :pairs], ref[0, cam, qry], rtol=0, atol=0)
    assert not plan['mask'][0, pairs:].any()
    num_query = mask.shape[2]
    sca = SpatialCrossAttention(embed_dims=8, num_heads=2, num_z_anchors=8,
                                plan_mode='packed', packed_pairs=(pairs - 1.5) / num_query)
    with pytest.raises(RuntimeError, match='raise packed_pairs'):
        sca.plan(ref, mask)


def test_grid_sample_impl_equals_the_gather():
    gen = torch.Generator().manual_seed(0)
    attn = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=2, num_points=3).double()
    with torch.no_grad():
        for p in attn.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=gen, dtype=p.dtype))
    query = torch.randn(2, 10, 8, generator=gen, dtype=torch.float64)
    ref = torch.rand(2, 10, 2, generator=gen, dtype=torch.float64)
    value = torch.randn(2, 4 * 5 + 2 * 3, 8, generator=gen, dtype=torch.float64)
    shapes = [(4, 5), (2, 3)]
    grid = MSDeformAttn(embed_dims=8, num_heads=2, num_levels=2, num_points=3,
                        impl='grid_sample').double()
    grid.load_state_dict(attn.state_dict())
    with torch.no_grad():
        fast = attn(query, ref, value, shapes)
        slow = grid(query, ref, value, shapes)
    torch.testing.assert_close(slow, fast, atol=1e-10, rtol=0)
    with pytest.raises(ValueError, match='impl'):
        MSDeformAttn(embed_dims=8, num_heads=2, impl='cuda')
