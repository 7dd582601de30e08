"""BEVFormer encoder: pillar geometry through the spatial cross-attention, ego-motion and BEV
augmentation, temporal self-attention alignment, gradients to every parameter, shapes,
determinism. Tiny CPU configs."""
import math

import numpy as np
import pytest
import torch

from tgrip.geometry.bev_grid import metric_to_cell
from tgrip.models.bev_encoders import (BEVFormerEncoder, SpatialCrossAttention,
                                       TemporalSelfAttention)
from tgrip.registry import MODELS

GRID = dict(xbound=(-8.0, 8.0, 1.0), ybound=(-8.0, 8.0, 1.0), zbound=(-10.0, 10.0, 20.0))
CAM_HEIGHT = 1.5


def rigid(yaw_deg=0.0, tx=0.0, ty=0.0, tz=0.0):
    yaw = math.radians(yaw_deg)
    mat = np.eye(4)
    mat[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    mat[:3, 3] = tx, ty, tz
    return mat


def camera(yaw_deg=0.0):
    """cam2ego of a camera at height CAM_HEIGHT looking along ego yaw ``yaw_deg`` (optical z
    forward, x right, y down)."""
    look = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # cam -> ego axes
    mat = rigid(yaw_deg)
    mat[:3, :3] = mat[:3, :3] @ look
    mat[2, 3] = CAM_HEIGHT
    return mat


def intrinsics(focal, img_h, img_w):
    return np.array([[focal, 0.0, (img_w - 1) / 2], [0.0, focal, (img_h - 1) / 2],
                     [0.0, 0.0, 1.0]])


def project(point_ego, cam2ego, cam2img):
    p = np.linalg.inv(cam2ego) @ np.append(point_ego, 1.0)
    assert p[2] > 0.1, 'test set-up: point behind the camera'
    uv = cam2img @ p[:3]
    return uv[:2] / uv[2]


def blob(img_h, img_w, stride, centres, channels=4, sigma=1.0):
    """(C, H_f, W_f) features: channel 0 is a Gaussian (sigma in feature cells) at each
    input-pixel centre (u, v); pixel centres at integers, feature cell j covers input pixels
    [s j - 0.5, s (j + 1) - 0.5]."""
    hf, wf = img_h // stride, img_w // stride
    yy, xx = torch.meshgrid(torch.arange(hf, dtype=torch.float64),
                            torch.arange(wf, dtype=torch.float64), indexing='ij')
    feat = torch.zeros(channels, hf, wf, dtype=torch.float64)
    for u, v in centres:
        uf, vf = (u + 0.5) / stride - 0.5, (v + 0.5) / stride - 0.5
        feat[0] += torch.exp(-((xx - uf) ** 2 + (yy - vf) ** 2) / (2 * sigma ** 2))
    return feat


def neutral_sca(enc):
    """The first layer's SCA with zero sampling offsets, uniform weights and identity
    projections, so its output is the mean image feature at the projected anchors."""
    sca = enc.layers[0].cross_attn
    eye = torch.eye(enc.embed_dims, dtype=torch.float64)
    with torch.no_grad():
        sca.deformable_attention.sampling_offsets.bias.zero_()
        sca.deformable_attention.value_proj.weight.copy_(eye)
        sca.output_proj.weight.copy_(eye)
    return sca.eval()


def sca_response(enc, feats, cam2img, cam2ego, ego2present, bev_aug, img_shape):
    """Channel-0 response (T, H, W) of the neutral SCA for every frame (batch 1)."""
    t = lambda a: torch.as_tensor(np.array(a), dtype=torch.float64)  # noqa: E731
    ref, mask = enc.project_pillars(t(cam2img)[None], t(cam2ego)[None], t(ego2present)[None],
                                    None if bev_aug is None else t(bev_aug)[None], img_shape)
    sca = neutral_sca(enc)
    h, w = enc.bev_shape
    out = []
    for i in range(ref.shape[1]):
        value, shapes = SpatialCrossAttention.flatten_img_feats([feats[i][None]])
        query = torch.zeros(1, h * w, enc.embed_dims, dtype=torch.float64)
        out.append(sca(query, value, shapes, ref[:, i], mask[:, i])[0, :, 0].view(h, w))
    return torch.stack(out)


def argmax_cell(resp):
    idx = int(torch.argmax(resp))
    return divmod(idx, resp.shape[-1])


def cell_of(x, y):
    return tuple(int(round(v)) for v in metric_to_cell([x, y], GRID))


# Geometry set-up: 64 x 128 image, 90 deg horizontal FOV, stride-2 features, ONE pillar anchor at
# the point's height so a single camera has no depth ambiguity.
IMG = (64, 128)
STRIDE = 2
HEIGHT = 0.4


def geometry_encoder():
    torch.manual_seed(0)
    return BEVFormerEncoder(GRID, embed_dims=4, num_layers=1, num_heads=1, num_points_self=1,
                            pillar_heights=(HEIGHT,), ffn_dims=8, dropout=0.0).double()


def frame_setup(points_per_frame, ego2present, cams=(0.0,), stride=STRIDE):
    """Per frame: blobs where the given ego(t) points project in each camera."""
    k = intrinsics(64.0, *IMG)
    cam2ego = np.stack([camera(c) for c in cams])
    feats = []
    for pts in points_per_frame:
        per_cam = []
        for n in range(len(cams)):
            centres = []
            for p in pts:
                q = np.linalg.inv(cam2ego[n]) @ np.append(p, 1.0)
                if q[2] > 0.1:
                    centres.append(project(p, cam2ego[n], k))
            per_cam.append(blob(*IMG, stride, centres))
        feats.append(torch.stack(per_cam))
    num_frames = len(points_per_frame)
    cam2img = np.broadcast_to(k, (num_frames, len(cams), 3, 3))
    cam2ego = np.broadcast_to(cam2ego, (num_frames, len(cams), 4, 4))
    return feats, cam2img, cam2ego, np.asarray(ego2present)


@pytest.mark.parametrize('stride', [1, 2, 4])
def test_sca_blob_reaches_its_bev_cell_and_follows_the_blob(stride):
    """Same intrinsics (input pixels) for every feature stride: no rescaling needed."""
    enc = geometry_encoder()
    feats, cam2img, cam2ego, e2p = frame_setup(
        [[(5.0, 1.0, HEIGHT)], [(6.0, -2.0, HEIGHT)]], [np.eye(4)] * 2, stride=stride)
    resp = sca_response(enc, feats, cam2img, cam2ego, e2p, None, IMG)
    assert cell_of(5.0, 1.0) == (2, 6)
    assert argmax_cell(resp[0]) == (2, 6)
    assert argmax_cell(resp[1]) == cell_of(6.0, -2.0) == (1, 9)
    assert resp[0].max() > 0.5 and resp[0, 1, 9] < 0.05


def test_sca_with_bev_aug_and_ego_motion():
    """A physical point seen by a past frame reaches the augmented-grid cell that contains it:
    p_ego(t) = inv(ego2present[t]) . A . v (augmentation in the present frame first)."""
    enc = geometry_encoder()
    bev_aug = rigid(25.0, 1.5, -0.5)  # aug2ego
    e2p = rigid(10.0, -2.0, 0.5)  # ego(t) -> ego(present)
    target = (3, 5)
    x, y = 8.0 - (target[0] + 1), 8.0 - (target[1] + 1)  # the cell's sample point, aug frame
    p_present = bev_aug @ np.array([x, y, HEIGHT, 1.0])
    p_t = np.linalg.inv(e2p) @ p_present
    feats, cam2img, cam2ego, e2p_arr = frame_setup([[p_t[:3]]], [e2p])
    resp = sca_response(enc, feats, cam2img, cam2ego, e2p_arr, bev_aug, IMG)
    assert argmax_cell(resp[0]) == target
    # The authors' order (A applied after the ego-motion, bug B) would look elsewhere.
    wrong = bev_aug @ np.linalg.inv(e2p) @ np.array([x, y, HEIGHT, 1.0])
    assert np.linalg.norm(wrong[:2] - p_t[:2]) > 1.0


@pytest.mark.parametrize('shift,axis', [((-2, 0), 0), ((1, 0), 0), ((0, 2), 1), ((0, -3), 1)])
def test_ego_translation_moves_the_response_by_k_cells(shift, axis):
    """Past frame whose ego sat k cells away: the same image blob lands k cells away."""
    enc = geometry_encoder()
    e2p = [rigid(tx=shift[0] * 1.0, ty=shift[1] * 1.0), np.eye(4)]
    pt = (5.0, 1.0, HEIGHT)
    feats, cam2img, cam2ego, e2p = frame_setup([[pt], [pt]], e2p)
    resp = sca_response(enc, feats, cam2img, cam2ego, e2p, None, IMG)
    past, present = argmax_cell(resp[0]), argmax_cell(resp[1])
    assert present == (2, 6)
    # +x (forward) is -row, +y (left) is -column
    k = shift[axis]
    expected = (present[0] - k, present[1]) if axis == 0 else (present[0], present[1] - k)
    assert past == expected


def test_projection_normalisation_and_validity():
    """Reference = ((u + 0.5) / W_img, (v + 0.5) / H_img) of the pinhole projection."""
    enc = geometry_encoder()
    pt = np.array([5.0, 1.0, HEIGHT])
    k = intrinsics(64.0, *IMG)
    uv = project(pt, camera(), k)
    ref, mask = enc.project_pillars(
        torch.as_tensor(k)[None, None, None], torch.as_tensor(camera())[None, None, None],
        torch.eye(4, dtype=torch.float64)[None, None], None, IMG)
    q = 2 * enc.bev_w + 6  # cell (2, 6) samples (5, 1)
    assert bool(mask[0, 0, 0, q, 0])
    expected = ((uv[0] + 0.5) / IMG[1], (uv[1] + 0.5) / IMG[0])
    np.testing.assert_allclose(ref[0, 0, 0, q, 0].numpy(), expected, atol=1e-9)
    assert not bool(mask[0, 0, 0, 15 * enc.bev_w + 8, 0])  # x = -8 m: behind the camera
    assert not bool(mask[0, 0, 0, 7 * enc.bev_w + 0, 0])  # (0, 7) m: outside the 90 deg FOV


def test_sca_rebatching_equals_per_camera_dense_loop():
    """The vectorised gather/scatter equals running every camera on all queries and masking."""
    torch.manual_seed(1)
    sca = SpatialCrossAttention(embed_dims=8, num_heads=2, num_z_anchors=3, dropout=0.0).double()
    for p in sca.parameters():
        torch.nn.init.normal_(p, std=0.3)
    bs, cams, nq, z = 2, 3, 10, 3
    query = torch.randn(bs, nq, 8, dtype=torch.float64)
    pos = torch.randn(nq, 8, dtype=torch.float64)
    value, shapes = SpatialCrossAttention.flatten_img_feats(
        [torch.randn(bs, cams, 8, 3, 5, dtype=torch.float64)])
    ref = torch.rand(bs, cams, nq, z, 2, dtype=torch.float64)
    mask = torch.rand(bs, cams, nq, z) > 0.6
    mask[:, 2] = False  # a camera that sees nothing
    out = sca(query, value, shapes, ref, mask, query_pos=pos)

    total = torch.zeros(bs, nq, 8, dtype=torch.float64)
    for n in range(cams):
        o = sca.deformable_attention(query + pos, ref[:, n], value[:, n], shapes,
                                     point_mask=mask[:, n])
        total += o * mask[:, n].any(-1, keepdim=True)
    hits = mask.any(-1).sum(1).clamp(min=1)[..., None]
    expected = query + sca.output_proj(total / hits)
    torch.testing.assert_close(out, expected)
    # a plan computed once (the encoder shares it between layers) gives the same result
    plan = SpatialCrossAttention.camera_plan(ref, mask)
    assert plan['index'].shape == (bs, cams, int(mask.any(-1).sum(-1).max()))
    assert not plan['slot_ok'][:, 2].any()  # the blind camera has no query
    assert torch.equal(sca(query, value, shapes, ref, mask, query_pos=pos, plan=plan), out)
    # gradients reach the query, the value and the weights through the re-batching
    query.requires_grad_(True)
    value.requires_grad_(True)
    sca(query, value, shapes, ref, mask, query_pos=pos).square().sum().backward()
    total = torch.zeros(bs, nq, 8, dtype=torch.float64)
    for n in range(cams):
        o = sca.deformable_attention(query + pos, ref[:, n], value[:, n], shapes,
                                     point_mask=mask[:, n])
        total = total + o * mask[:, n].any(-1, keepdim=True)
    q_grad, v_grad = query.grad.clone(), value.grad.clone()
    query.grad = value.grad = None
    (query + sca.output_proj(total / hits)).square().sum().backward()
    torch.testing.assert_close(q_grad, query.grad)
    torch.testing.assert_close(v_grad, value.grad)


def test_tsa_reads_the_previous_bev_at_the_same_cell():
    """All frames share the present grid: with zero offsets and all weight on the previous-BEV
    level, TSA copies the previous BEV cell for cell (non-square grid: no row/col transpose);
    a +1-cell x offset reads the next column (x = column, y = row)."""
    h, w, c = 5, 3, 4
    tsa = TemporalSelfAttention(embed_dims=c, num_heads=1, num_points=1, dropout=0.0).double()
    attn = tsa.attn
    with torch.no_grad():
        attn.sampling_offsets.bias.zero_()
        attn.attention_weights.bias.copy_(torch.tensor([30.0, -30.0]))  # level 0 = previous
        attn.value_proj.weight.copy_(torch.eye(c))
        attn.output_proj.weight.copy_(torch.eye(c))
    prev = torch.randn(1, h * w, c, dtype=torch.float64)
    query = torch.zeros(1, h * w, c, dtype=torch.float64)
    torch.testing.assert_close(tsa(query, (h, w), prev_bev=prev), prev, atol=1e-9, rtol=0)
    with torch.no_grad():
        attn.sampling_offsets.bias.copy_(torch.tensor([1.0, 0.0, 1.0, 0.0]))
    out = tsa(query, (h, w), prev_bev=prev).view(h, w, c)
    grid = prev.view(h, w, c)
    torch.testing.assert_close(out[:, :-1], grid[:, 1:], atol=1e-9, rtol=0)
    torch.testing.assert_close(out[:, -1], torch.zeros_like(out[:, -1]), atol=1e-9, rtol=0)


# Small end-to-end config: 16 x 16 grid, C = 32, 2 layers, 2 heads, front + rear cameras,
# 32 x 64 images, stride-8 features.
def small_inputs(bs=2, num_frames=2, channels=32, stride=8, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    img_h, img_w = 32, 64
    feats = torch.randn(bs, num_frames, 2, channels, img_h // stride, img_w // stride,
                        generator=g).to(dtype)
    k = torch.as_tensor(intrinsics(16.0, img_h, img_w), dtype=dtype)
    cam2ego = torch.as_tensor(np.stack([camera(0.0), camera(180.0)]), dtype=dtype)
    cam2img = k.expand(bs, num_frames, 2, 3, 3)
    cam2ego = cam2ego.expand(bs, num_frames, 2, 4, 4)
    e2p = torch.stack([torch.as_tensor(rigid(-4.0 * (num_frames - 1 - t), -1.5 * (
        num_frames - 1 - t)), dtype=dtype) for t in range(num_frames)])
    e2p = e2p.expand(bs, num_frames, 4, 4)
    bev_aug = torch.as_tensor(rigid(12.0, 1.0, -0.5), dtype=dtype).expand(bs, 4, 4)
    return feats, cam2img, cam2ego, e2p, bev_aug, (img_h, img_w)


def small_encoder(grid=GRID, **kwargs):
    cfg = dict(embed_dims=32, num_layers=2, num_heads=2, num_points_self=2, ffn_dims=64)
    cfg.update(kwargs)
    return BEVFormerEncoder(grid, **cfg)


def test_every_parameter_gets_a_gradient():
    torch.manual_seed(0)
    enc = small_encoder().train()
    inputs = small_inputs()
    out = enc(*inputs)
    g = torch.Generator().manual_seed(1)
    (out * torch.randn(out.shape, generator=g)).sum().backward()
    dead = [n for n, p in enc.named_parameters()
            if p.requires_grad and (p.grad is None or p.grad.abs().max() <= 1e-8)]
    assert not dead, f'parameters without gradient: {dead}'
    assert len(enc.layers) == 2


def test_history_no_grad():
    torch.manual_seed(0)
    enc = small_encoder(history_no_grad=True).eval()
    feats = small_inputs()[0].requires_grad_()
    out = enc(feats, *small_inputs()[1:])
    # (a plain sum would be ~0-gradient: the last LayerNorm's channels sum to a constant)
    (out[:, -1] * torch.randn(out[:, -1].shape)).sum().backward()
    assert torch.all(feats.grad[:, :-1] == 0) and feats.grad[:, -1].abs().mean() > 1e-4
    with torch.no_grad():
        enc.history_no_grad = False
        torch.testing.assert_close(enc(*small_inputs()), out.detach())


def test_deterministic_with_a_fixed_seed():
    outs = []
    for _ in range(2):
        torch.manual_seed(3)
        enc = small_encoder().train()  # dropout on: same seed, same masks
        outs.append(enc(*small_inputs(seed=4)))
    torch.testing.assert_close(outs[0], outs[1], atol=0, rtol=0)


def test_shapes_non_square_grid_levels_dtype_and_registry():
    grid = dict(xbound=(-8.0, 8.0, 1.0), ybound=(-6.0, 6.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    torch.manual_seed(0)
    enc = MODELS.build(dict(type='BEVFormerEncoder', bev_grid=grid, embed_dims=32, num_layers=2,
                            num_heads=2, num_points_self=2, ffn_dims=64, num_feature_levels=2))
    assert enc.bev_shape == (16, 12) and enc.bev_queries.shape == (16 * 12, 32)
    feats, *rest = small_inputs(bs=1, num_frames=3)
    lvl2 = torch.nn.functional.avg_pool2d(feats.flatten(0, 2), 2).view(1, 3, 2, 32, 2, 4)
    out = enc([feats, lvl2], *rest)
    assert out.shape == (1, 3, 32, 16, 12)
    assert torch.isfinite(out).all()
    enc64 = enc.double()
    feats64, *rest64 = small_inputs(bs=1, num_frames=3, dtype=torch.float64)
    lvl2 = torch.nn.functional.avg_pool2d(feats64.flatten(0, 2), 2).view(1, 3, 2, 32, 2, 4)
    assert enc64([feats64, lvl2], *rest64).dtype == torch.float64
    with pytest.raises(ValueError, match='feature level'):
        enc64(feats64, *rest64)


def test_runs_under_bf16_autocast():
    torch.manual_seed(0)
    enc = small_encoder(num_layers=1).eval()
    inputs = small_inputs(bs=1)
    with torch.no_grad():
        ref = enc(*inputs)
        with torch.autocast('cpu', dtype=torch.bfloat16):
            out = enc(inputs[0].bfloat16(), *inputs[1:])
    assert out.shape == ref.shape and torch.isfinite(out).all()
    assert (out.float() - ref).abs().mean() < 0.1  # bf16 rounding only


def test_paper_config_sizes():
    """Long-range grid, C=128, 6 layers, 4 heads, 8 SA points, FFN 1024 (no forward)."""
    enc = BEVFormerEncoder(dict(xbound=(-50, 50, 0.5), ybound=(-50, 50, 0.5),
                                zbound=(-10, 10, 20)))
    assert enc.bev_shape == (200, 200) and enc.num_z_anchors == 8
    assert enc.bev_queries.numel() == 5_120_000
    per_layer = sum(p.numel() for p in enc.layers[0].parameters())
    assert len(enc.layers) == 6 and per_layer == 391_840
    # cell (99, 99) samples the ego origin (GT convention, not the cell centre)
    np.testing.assert_allclose(enc._pillar_points.view(200, 200, 8, 4)[99, 99, 0, :2], [0, 0])


def test_layer_chunked_feed_forward_equals_ffn(monkeypatch):
    """The eval-mode feed-forward (chunks of ``ffn_chunk`` queries) equals the layer's
    nn.Sequential FFN, also when the query count is not a multiple of the chunk, with autograd
    off and on (the same gradients); training mode runs the Sequential itself."""
    from tgrip.models.bev_encoders.bevformer_layer import BEVFormerLayer
    torch.manual_seed(0)
    # no dropout: training mode's Sequential then computes what eval mode does
    layer = BEVFormerLayer(embed_dims=16, num_heads=2, ffn_dims=32, dropout=0.0,
                           ffn_chunk=7).eval()
    rows = []
    addmm = torch.addmm
    monkeypatch.setattr(torch, 'addmm', lambda *a, **k: rows.append(a[1].shape[0]) or
                        addmm(*a, **k))
    query = torch.randn(2, 30, 16)
    with torch.no_grad():
        chunked = layer.feed_forward(query)
        torch.testing.assert_close(chunked, layer.ffn(query), rtol=1e-6, atol=1e-6)
    assert rows == [7, 7] * 8 + [4, 4]  # 60 rows: 8 chunks of 7 and one of 4, two products
    grads = []
    for train in (False, True):
        rows.clear()
        layer.train(train)
        q = query.clone().requires_grad_()
        layer.feed_forward(q).square().sum().backward()
        grads.append(q.grad)
        assert bool(rows) != train  # the chunks in eval mode, the Sequential in training
    assert grads[0].abs().sum() > 0
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match='ffn_chunk'):
        BEVFormerLayer(embed_dims=16, num_heads=2, ffn_chunk=0)
    with pytest.raises(ValueError, match="now called 'impl'"):
        BEVFormerLayer(embed_dims=16, num_heads=2, self_attn_cfg=dict(sampling='grid_sample'))
