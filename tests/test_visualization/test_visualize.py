"""Pictures: the drawing functions, tools/visualize.py from a (random-init) tiny checkpoint, and
the visualisation hook writing under ``tools/test.py --show-dir``."""
import glob
import os.path as osp

import numpy as np
import pytest
import torch
from mmengine.config import Config
from PIL import Image

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool
from tgrip.utils import resolve_config_refs
from tgrip.visualization import (EGO_SIZE, cosine_similarity_map, ego_box_pixels, pca_rgb,
                                 render_instance_future, write_gif)

# the demo's stage-2 config with the tiny random-init teacher (no sentence encoder, no cache)
DEMO_TGRIP = osp.join(REPO_ROOT, 'tests', 'fixtures', 'demo_tgrip_tiny_teacher.py')


def _colours(path):
    img = np.asarray(Image.open(path).convert('RGB'))
    return len(np.unique(img.reshape(-1, 3), axis=0))


def demo_options(root):
    opts = []
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        opts += [f'{loader}.dataset.data_root={root}/']
    return opts


def test_instance_future_alpha_ego_and_colours():
    grid = dict(xbound=(-10.0, 10.0, 1.0), ybound=(-10.0, 10.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    ids = np.zeros((3, 20, 20), np.int64)
    for t in range(3):
        ids[t, 2 + 2 * t:4 + 2 * t, 3:5] = 1  # moves backwards over time
    pic = render_instance_future(ids, grid, scale=2, min_alpha=0.2)
    assert pic.shape == (40, 40, 3) and pic.dtype == np.uint8
    present, last = pic[2 * 2 + 1, 3 * 2 + 1], pic[6 * 2 + 2, 3 * 2 + 1]
    # the present is the opaque palette colour, the last frame is paler (closer to white)
    assert present.astype(int).sum() < last.astype(int).sum() < 3 * 255
    # black ego box at the centre, 4.087 m long (rows) x 1.562 m wide (columns)
    box = ego_box_pixels(grid, 2)
    assert np.allclose(np.ptp(box[:, 1]), EGO_SIZE[0] * 2) and \
        np.allclose(np.ptp(box[:, 0]), EGO_SIZE[1] * 2)
    assert (pic[19, 19] == 0).all()


def test_pca_and_similarity():
    feats = torch.randn(8, 6, 5)
    rgb = pca_rgb(feats)
    assert rgb.shape == (6, 5, 3) and rgb.min() == 0 and rgb.max() == 255
    emb = feats[:, 2, 3]
    sim = cosine_similarity_map(feats, emb)
    assert sim.shape == (6, 5) and np.isclose(sim[2, 3], 1.0, atol=1e-5) and sim.max() <= 1 + 1e-6


def test_gif_over_frames(tmp_path):
    frames = [np.full((10, 12, 3), v, np.uint8) for v in (0, 128, 255)]
    path = write_gif(frames + [np.zeros((8, 8, 3), np.uint8)], str(tmp_path / 'a.gif'))
    with Image.open(path) as gif:
        assert gif.n_frames == 4 and gif.size == (12, 10)


@pytest.fixture(scope='module')
def random_ckpt(tmp_path_factory):
    """A random-init tiny TGRIP with a semantic head (the demo teacher config), saved."""
    from mmengine.registry import init_default_scope

    from tgrip.registry import MODELS
    init_default_scope('tgrip')
    cfg = resolve_config_refs(Config.fromfile(DEMO_TGRIP))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    path = tmp_path_factory.mktemp('vis_ckpt') / 'random.pth'
    torch.save(dict(meta=dict(epoch=0), state_dict=model.state_dict()), str(path))
    return str(path)


def test_visualize_tool_writes_pngs_and_gif(demo_dataroot, random_ckpt, tmp_path):
    tool = load_tool('visualize')
    out = tmp_path / 'vis'
    # no semantic cache: the pictures go without the teacher target, and say so
    with pytest.warns(UserWarning, match='no teacher targets'):
        written = tool.main([DEMO_TGRIP, random_ckpt, '--out-dir', str(out), '--indices', '0',
                             '--prompts', 'car', 'truck', '--cfg-options',
                             *demo_options(demo_dataroot),
                             f'semantic_cache.root={tmp_path / "no_cache"}'])
    pngs = [p for p in written if p.endswith('.png')]
    gifs = [p for p in written if p.endswith('.gif')]
    assert len(pngs) == 1 and len(gifs) == 1
    for p in written:
        assert osp.getsize(p) > 1000 and _colours(p) > 2
    img = np.asarray(Image.open(pngs[0]).convert('RGB'))
    # cameras | GT | prediction, then PCA | 2 similarity maps; the top row (cameras as tall as
    # the 3 px/cell BEV panels) is the wider one and sets the canvas: the bottom row is scaled
    # up to the full width, so neither row leaves the canvas half blank
    from tgrip.geometry.bev_grid import bev_grid_size
    h, w = bev_grid_size(dict(resolve_config_refs(Config.fromfile(DEMO_TGRIP)).model.bev_grid))
    assert img.shape[1] > 3 * 3 * w + 2 * 4 and img.shape[0] > 2 * 3 * h
    top, bottom = img[16:16 + 3 * h], img[-3 * h:]
    for row in (top, bottom):  # each row's last panel (framed in black) reaches the right edge
        assert (row[:, -3:] < 50).all(-1).any(), 'a row does not span the canvas'


def test_window_layout_fills_the_canvas():
    """Cameras | GT | prediction on top, the semantic panels below; each row is scaled to the
    full canvas width (no row uses a third of it), BEV panels stay square."""
    from mmengine.structures import BaseDataElement

    from tgrip.visualization import BEVInstanceVisualizer
    grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0), zbound=(-10.0, 10.0, 20.0))
    inst = np.zeros((6, 80, 80), np.int64)
    inst[:, 10:14, 20:30] = 1
    sample = BaseDataElement(metainfo=dict(scene_name='s', token='abc'),
                             gt_instance=torch.as_tensor(inst), pred_instance=torch.as_tensor(inst))
    vis = BEVInstanceVisualizer(name='test_window_layout', bev_grid=grid, scale=3)
    cams = np.full((6, 112, 200, 3), 90, np.uint8)
    for prompts in (1, 5):  # the top row wider, then the bottom row wider
        text = {f'p{i}': torch.randn(8) for i in range(prompts)}
        pic = vis.compose(sample, cams, torch.randn(8, 80, 80), text)
        boxes = dict(vis.layout)
        assert list(boxes) == ['cameras', 'GT', 'prediction', 'semantic PCA',
                               *[f'sim: p{i}' for i in range(prompts)]]
        assert boxes['cameras'][0] == 0 and boxes['semantic PCA'][0] == 0
        for last in ('prediction', f'sim: p{prompts - 1}'):
            assert pic.shape[1] - 4 <= boxes[last][2] <= pic.shape[1]
        for name, (x0, y0, x1, y1) in boxes.items():
            if name != 'cameras':
                assert abs((x1 - x0) - (y1 - y0)) <= 1, (name, boxes[name])
                assert y1 - y0 >= 3 * 80 - 2  # never smaller than 3 px per cell (rounding)
        # the narrower row grew to the width: its panels are larger than 3 px per cell
        grown = 'GT' if prompts == 5 else 'semantic PCA'
        assert boxes[grown][3] - boxes[grown][1] > 3 * 80 * 1.2


def _panel_titles(vis, semantic, target):
    """The titles the visualizer writes on its semantic panels (label() intercepted)."""
    from tgrip.visualization import bev_visualizer
    titles, real = [], bev_visualizer.label

    def spy(img, text, *args, **kwargs):
        titles.append(text)
        return real(img, text, *args, **kwargs)
    bev_visualizer.label = spy
    try:
        vis.semantic_panels(semantic, target=target)
    finally:
        bev_visualizer.label = real
    return titles


def test_target_panel_shares_the_pca_basis():
    """Teacher target and prediction on one basis: a prediction equal to the target (up to a
    positive scale per cell) gets exactly the target's colours and cosine 1.00."""
    from mmengine.structures import BaseDataElement

    from tgrip.visualization import BEVInstanceVisualizer, semantic_target_map
    index = np.zeros((6, 6), np.int64)
    index[1:3, 1:3], index[3:5, 3:6] = 1, 2
    ignore = np.zeros((6, 6), bool)
    ignore[0, 5] = True
    table = np.array([[0, 0, 0], [1, 0, 0], [0, 0.6, 0.8]], np.float32)
    sample = BaseDataElement(gt_semantic_index=torch.as_tensor(index),
                             gt_semantic_table=torch.as_tensor(table),
                             gt_semantic_ignore=torch.as_tensor(ignore))
    target = semantic_target_map(sample)
    dense, _, _ = target
    assert dense.shape == (3, 6, 6) and np.allclose(dense[:, 4, 4], table[2])
    pred = dense * np.linspace(0.5, 3.0, 36).reshape(1, 6, 6).astype(np.float32)
    vis = BEVInstanceVisualizer(name='test_target_panel', scale=8)
    panels = vis.semantic_panels(torch.as_tensor(pred), target=target)
    assert len(panels) == 3  # target, prediction there, full-map PCA
    # colour of each cell at its centre pixel; rows 0-1 carry the panel's label
    cells = [p[4::8, 4::8][2:] for p in panels]
    tgt, there = cells[0], cells[1]
    assert tgt.shape == (4, 6, 3)
    assert (tgt == there).all()
    lower = index[2:]
    assert (tgt[lower == 0] == 255).all()  # background white
    assert (tgt[lower == 1][0] != tgt[lower == 2][0]).any()  # two embeddings, two colours
    assert not (tgt[lower == 2] == 255).all(-1).any()
    assert 'cos 1.00' in _panel_titles(vis, torch.as_tensor(pred), target)[1]
    assert semantic_target_map(BaseDataElement()) is None


def test_show_dir_writes_pictures(demo_dataroot, random_ckpt, tmp_path):
    tool = load_tool('test')
    work = tmp_path / 'work'
    with pytest.warns(UserWarning, match='no teacher targets'):
        tool.main([DEMO_TGRIP, random_ckpt, '--work-dir', str(work), '--show-dir', 'pics',
                   '--cfg-options', *demo_options(demo_dataroot),
                   'test_dataloader.dataset.indices=1', 'default_hooks.visualization.semantic=True',
                   'default_hooks.visualization.prompts=[truck]',
                   f'semantic_cache.root={tmp_path / "no_cache"}'])
    pngs = glob.glob(str(work / '*' / 'pics' / '*.png'))
    gifs = glob.glob(str(work / '*' / 'pics' / '*.gif'))
    assert len(pngs) == 1 and len(gifs) == 1, (pngs, gifs)
    assert _colours(pngs[0]) > 2


def test_pictures_of_a_trained_stage2_checkpoint(demo_dataroot, tmp_path_factory, tmp_path):
    """The demo chain in miniature: tools/train.py trains the stage-2 demo model (semantic head,
    tiny teacher cache) for one epoch, then tools/visualize.py draws that checkpoint with the
    teacher targets; every panel is there and non-trivial."""
    import subprocess
    import sys

    from tests.fixtures.teacher_fixtures import demo_cache
    cache = demo_cache(tmp_path_factory, demo_dataroot)
    work = tmp_path / 'stage2'
    cfg = osp.join(REPO_ROOT, 'tests', 'fixtures', 'tgrip_tiny_stage2.py')
    # the cache root reaches LoadSemanticTargets through the tools' late binding
    opts = demo_options(demo_dataroot) + [f'semantic_cache.root={cache}']
    out = subprocess.run([sys.executable, osp.join(REPO_ROOT, 'tools', 'train.py'), cfg,
                          '--work-dir', str(work), '--cfg-options', *opts], cwd=REPO_ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, (out.stdout + out.stderr)[-4000:]
    ckpt = work / 'epoch_1.pth'
    assert ckpt.is_file()

    tool = load_tool('visualize')
    pics = tmp_path / 'pics'
    written = tool.main([cfg, str(ckpt), '--out-dir', str(pics), '--indices', '0', '1',
                         '--prompts', 'car', 'truck', '--cfg-options', *opts])
    pngs = sorted(p for p in written if p.endswith('.png'))
    gifs = [p for p in written if p.endswith('.gif')]
    assert len(pngs) == 2 and len(gifs) == 1
    with Image.open(gifs[0]) as gif:
        assert gif.n_frames == 2
    from tgrip.geometry.bev_grid import bev_grid_size
    h, w = bev_grid_size(dict(resolve_config_refs(Config.fromfile(cfg)).model.bev_grid))
    for path in pngs:
        img = np.asarray(Image.open(path).convert('RGB'))
        # bottom row: teacher target | prediction there | PCA | 2 similarity maps (3 px/cell)
        assert img.shape[1] == 5 * 3 * w + 4 * 4, img.shape
        target = img[-3 * h + 1:-1, 1:3 * w - 1]
        colours = np.unique(target.reshape(-1, 3), axis=0)
        white = (target == 255).all(-1).mean()
        assert len(colours) > 3 and 0.5 < white < 1.0, (len(colours), white)
        assert _colours(path) > 50

    # tools/test.py --show-dir draws the same pictures through the hook (teacher targets too)
    load_tool('test').main([cfg, str(ckpt), '--work-dir', str(tmp_path / 'test'), '--show-dir',
                             'pics', '--cfg-options', *opts, 'test_dataloader.dataset.indices=2',
                             'default_hooks.visualization.semantic=True',
                             'default_hooks.visualization.prompts=[car,truck]'])
    shown = sorted(glob.glob(str(tmp_path / 'test' / '*' / 'pics' / '*.png')))
    assert len(shown) == 2, shown
    for mine, hook in zip(pngs, shown):
        assert osp.basename(mine).split('_', 1)[1] == osp.basename(hook).split('_', 1)[1]
        assert np.array_equal(np.asarray(Image.open(mine)), np.asarray(Image.open(hook)))


def test_show_dir_without_a_visualization_hook_is_a_clear_error(random_ckpt):
    tool = load_tool('test')
    args = tool.parse_args([DEMO_TGRIP, random_ckpt, '--show-dir', 'pics', '--cfg-options',
                            'default_hooks.visualization=None'])
    with pytest.raises(KeyError, match='default_hooks.visualization'):
        tool.build_cfg(args)


def test_prompt_texts_follow_the_teacher():
    """One-word prompts become the teacher's own class prompt (what its targets were made of);
    other words its template; sentences stay as they are. The open_clip (visual-cue) teachers
    keep the CLIP template."""
    from types import SimpleNamespace

    from tgrip.registry import TEACHERS
    from tgrip.teachers import NOUN_PROMPTS, SentenceTextTeacher
    from tgrip.visualization.semantic_query import prompt_embeddings, prompt_texts
    from tests.fixtures.teacher_fixtures import TINY_TEACHER
    clip = TEACHERS.build(dict(TINY_TEACHER, device='cpu'))
    assert prompt_texts(['truck', 'police', 'lorry', 'a red bus'], clip) == [
        'a photo of a truck', 'a photo of a police car', 'a photo of a lorry', 'a red bus']
    sentence = SimpleNamespace(prompts=NOUN_PROMPTS,
                               PROMPT_TEMPLATE=SentenceTextTeacher.PROMPT_TEMPLATE)
    assert prompt_texts(['bus', 'ambulance', 'lorry', 'van'], sentence) == [
        'a bus', 'an ambulance', 'a lorry', 'a van']
    assert prompt_texts(['truck']) == ['a photo of a truck']  # no teacher: the CLIP template
    emb = prompt_embeddings(dict(TINY_TEACHER), ['truck', 'a photo of a truck'])
    assert torch.allclose(emb['truck'], emb['a photo of a truck'])


def test_similarity_maps_are_drawn_on_predicted_vehicle_cells():
    """similarity_cells='predicted' (default): the prompt heatmaps of the window picture and of
    the query picture are grey off the present frame's predicted vehicles and a heatmap on them;
    'all' draws every cell."""
    from mmengine.structures import BaseDataElement

    from tgrip.visualization import BEVInstanceVisualizer
    from tgrip.visualization.bev_visualizer import OFF_CELL_GREY
    grid = dict(xbound=(-40.0, 40.0, 1.0), ybound=(-40.0, 40.0, 1.0))
    seg = np.zeros((6, 80, 80), np.int64)
    seg[0, 10:20, 30:50] = 1  # present frame (output frame 0)
    seg[1:, 60:70, 5:15] = 1  # future frames only: not a present vehicle
    meta = dict(output_frames=[0, 1, 2, 3, 4, 5])
    sample = BaseDataElement(metainfo=meta, pred_segmentation=torch.as_tensor(seg),
                             pred_instance=torch.as_tensor(seg))
    torch.manual_seed(0)
    semantic, emb = torch.randn(8, 80, 80), torch.randn(8)
    scale = 3
    for mode in ('predicted', 'all'):
        vis = BEVInstanceVisualizer(name=f'test_similarity_cells_{mode}', bev_grid=grid,
                                    scale=scale, similarity_cells=mode)
        for draw, panel in ((lambda: vis.compose(sample, None, semantic, {'p': emb}), 'sim: p'),
                            (lambda: vis.compose_query(sample, 'p', semantic, emb), '"p"')):
            pic = draw()
            x0, y0, x1, y1 = dict(vis.layout)[panel]
            assert (x1 - x0, y1 - y0) == (80 * scale, 80 * scale), panel
            centre = pic[y0 + 1:y1:scale, x0 + 1:x1:scale]  # one pixel per cell
            grey = (centre == OFF_CELL_GREY).all(-1)  # (80, 80)
            assert not grey[10:20, 30:50].any(), (mode, panel)  # present vehicles: heatmap
            below_title = grey[25:79, 1:79]
            if mode == 'predicted':
                assert below_title.all(), (mode, panel)  # off the vehicles (and future-only)
            else:
                assert not below_title.any(), (mode, panel)
    with pytest.raises(ValueError, match='similarity_cells'):
        BEVInstanceVisualizer(name='test_similarity_cells_bad', similarity_cells='vehicles')
