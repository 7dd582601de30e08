"""Every standalone config under configs/: loads, builds, and agrees with itself.

Checked per config: one BEV grid in dataset (train / val / test), targets, model and post-processing;
the BEVInstanceMetric evaluators and best-by-``bev/vpq`` checkpoints; the paper's recipe per
stage; for stage-2 (TGRIP) configs the semantic head width = the teacher's embedding width = the
semantic-GT transform's, that transform right after GenerateBEVTargets, and the stage-1 config
it loads from. Models are built with the config's own grid, post-processing and semantic head on
the tiny backbone (paper-size builds take seconds each); the paper-size model is built once.
"""
import glob
import os.path as osp

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope

from conftest import REPO_ROOT
from tgrip.registry import MODELS, TRANSFORMS
from tgrip.utils import resolve_config_refs

CONFIG_DIR = osp.join(REPO_ROOT, 'configs')
TINY_MODEL = osp.join(CONFIG_DIR, '_base_', 'models', 'tgrip_tiny.py')
# every config but the _base_ fragments (not standalone: no model, or no dataset, or no grid)
CONFIGS = sorted(p for p in glob.glob(osp.join(CONFIG_DIR, '**', '*.py'), recursive=True)
                 if f'{osp.sep}_base_{osp.sep}' not in p)
IDS = [osp.relpath(p, CONFIG_DIR) for p in CONFIGS]
PAPER = [p for p in CONFIGS if f'{osp.sep}demo{osp.sep}' not in p]
SHORT_GRID = dict(xbound=(-15.0, 15.0, 0.15), ybound=(-15.0, 15.0, 0.15))
LONG_GRID = dict(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5))

# One row per row of the paper's Tables I-III (long and short range): the config of each.
PAPER_ROWS = {
    'baseline (Tables I-III, no teacher)': 'baseline_{r}.py',
    'TGRIP CLIP-B/16 (Table I, II; III "Visual")': 'tgrip_clipb16_{r}.py',
    'TGRIP CLIP-L/14 (Tables I, II)': 'tgrip_clipl14_{r}.py',
    'CLIP-B/32 (Table II)': 'ablations/teacher/tgrip_clipb32_{r}.py',
    'SigLIP2-B/16 (Table II)': 'ablations/teacher/tgrip_siglip2b16_{r}.py',
    'Text Class (Table III)': 'ablations/cue/tgrip_clipb16_{r}_text.py',
    'Visual + Class (Table III)': 'ablations/cue/tgrip_clipb16_{r}_visual-class.py',
}
# image teachers by config prefix; the cue ablations use CLIP-B/16's other towers
TEACHERS = {
    'tgrip_clipb16': ('OpenCLIPImageTeacher', 'ViT-B-16', 512),
    'tgrip_clipl14': ('OpenCLIPImageTeacher', 'ViT-L-14', 768),
    'tgrip_clipb32': ('OpenCLIPImageTeacher', 'ViT-B-32', 512),
    'tgrip_siglip2b16': ('OpenCLIPImageTeacher', 'ViT-B-16-SigLIP2', 768),
}
CUES = {'text': 'OpenCLIPTextTeacher', 'visual-class': 'FusedTeacher'}


def expected_teacher(path):
    """(type, model_name, embed_dim) a paper config's name promises."""
    stem = osp.splitext(osp.basename(path))[0].replace('tgrip_official_', 'tgrip_')
    prefix, _, cue = stem.replace('_long', '|').replace('_short', '|').partition('|')
    kind, name, dim = TEACHERS[prefix]
    if cue:
        kind = CUES[cue.lstrip('_')]
    return kind, name, dim


def grid_key(grid):
    return {k: tuple(float(v) for v in grid[k]) for k in ('xbound', 'ybound')}


def pipeline_types(pipeline):
    return [t['type'] for t in pipeline]


def load(path):
    """The config as every tool sees it: read, then the late-bound teacher fields filled."""
    return resolve_config_refs(Config.fromfile(path))


def is_official(path):
    return f'{osp.sep}official{osp.sep}' in path


def is_stage2(cfg):
    return cfg.model.get('semantic_head') is not None


def is_control(cfg):
    """A stage-2 schedule without the semantic head (configs/demo/demo_tgrip_no_head.py)."""
    return not is_stage2(cfg) and cfg.get('stage1_config') is not None


def tiny_swap(cfg):
    """The config's model with the tiny backbone / encoder / heads, keeping what configs vary:
    grid, post-processing, semantic head width (on the tiny head's input), losses."""
    tiny = Config.fromfile(TINY_MODEL)
    model = tiny.model
    model.bev_grid = cfg.model.bev_grid
    model.postprocess = cfg.model.postprocess
    model.head.losses = cfg.model.head.losses
    if is_stage2(cfg):
        model.semantic_head = dict(tiny.semantic_head,
                                   out_channels=cfg.model.semantic_head.out_channels,
                                   loss_semantic=cfg.model.semantic_head.loss_semantic)
    return model


def test_every_paper_row_has_its_configs():
    assert len(CONFIGS) >= 14
    for row, pattern in PAPER_ROWS.items():
        for rng in ('long', 'short'):
            path = osp.join(CONFIG_DIR, pattern.format(r=rng))
            assert osp.isfile(path), f'{row}, {rng} range: {path} is missing'


@pytest.mark.parametrize('path', CONFIGS, ids=IDS)
def test_config_is_consistent_and_builds(path):
    cfg = load(path)
    init_default_scope('tgrip')
    # ---- one grid: dataset (train / val / test), model
    grid = grid_key(cfg.bev_grid)
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        assert grid_key(cfg[loader].dataset.bev_grid) == grid, f'{loader} grid'
    assert grid_key(cfg.model.bev_grid) == grid, 'model grid'
    if f'{osp.sep}demo{osp.sep}' not in path:
        assert grid == grid_key(SHORT_GRID if '_short' in path else LONG_GRID)
    # GenerateBEVTargets reads the grid from the dataset items, never its own
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        for t in cfg[loader].dataset.pipeline:
            assert 'bev_grid' not in t, f'{t["type"]} must take the dataset grid'
    # ---- post-processing per range (authors: kernel 5 long, 13 short; the demo's 1 m cells: 3)
    kernel = cfg.model.postprocess.nms_kernel
    if f'{osp.sep}demo{osp.sep}' in path:
        assert kernel == 3
    else:
        assert kernel == (13 if '_short' in path else 5)

    # ---- evaluation: the registered metric, best checkpoint by VPQ
    assert cfg.val_evaluator.type == 'BEVInstanceMetric'
    test_metrics = cfg.test_evaluator if isinstance(cfg.test_evaluator, list) else \
        [cfg.test_evaluator]
    assert test_metrics[0].type == 'BEVInstanceMetric'
    if len(test_metrics) > 1:  # + the semantic metric: the head runs in predict, targets load
        assert [m.type for m in test_metrics[1:]] == ['BEVSemanticMetric']
        assert cfg.model.test_cfg.semantic and cfg.model.semantic_head is not None
        assert 'LoadSemanticTargets' in pipeline_types(cfg.test_dataloader.dataset.pipeline)
        (sem, ) = test_metrics[1:]
        assert -1.0 <= sem.threshold <= 1.0  # resolved (the teacher's semantic_iou_threshold)
        assert sem.teacher == cfg.semantic_teacher and sem.cache_root == cfg.semantic_cache.root
        if f'{osp.sep}demo{osp.sep}' not in path:  # paper configs: no head cost in validation
            assert cfg.model.test_cfg.semantic == 'auto'
            assert sem.threshold == cfg.semantic_iou_threshold
    elif is_stage2(cfg) and not is_official(path):
        raise AssertionError('a stage-2 paper config reports the semantic metric in test')
    ckpt = cfg.default_hooks.checkpoint
    assert ckpt.save_best == 'bev/vpq' and ckpt.rule == 'greater'

    # ---- pipelines: every transform builds (the semantic one needs its cache: checked below)
    for loader in ('train_dataloader', 'val_dataloader'):
        for t in cfg[loader].dataset.pipeline:
            if t['type'] != 'LoadSemanticTargets':
                TRANSFORMS.build(t)
    train_types = pipeline_types(cfg.train_dataloader.dataset.pipeline)
    assert train_types[-1] == 'PackBEVInputs'
    assert 'LoadSemanticTargets' not in pipeline_types(cfg.val_dataloader.dataset.pipeline)

    hooks = [h['type'] for h in cfg.get('custom_hooks', [])]
    if is_stage2(cfg):
        teacher = cfg.semantic_teacher
        # the teacher config describes itself with its width (no weights are loaded)
        from tgrip.teachers import describe_teacher
        dim = describe_teacher(teacher)['embed_dim']
        # head width = teacher width = the semantic-GT transform's width and teacher
        assert cfg.model.semantic_head.out_channels == dim
        i = train_types.index('LoadSemanticTargets')
        assert train_types[i - 1] == 'GenerateBEVTargets'
        sem = cfg.train_dataloader.dataset.pipeline[i]
        assert sem['teacher'] == teacher and sem['embed_dim'] == dim
        assert sem['cache_root'] == cfg.semantic_cache['root']
        if f'{osp.sep}demo{osp.sep}' not in path:
            assert (teacher['type'], teacher['model_name'], dim) == expected_teacher(path)
        if is_official(path):
            # the authors' weights come from the converter (the user's file), no stage 1
            assert cfg.stage1_config is None and cfg.load_from is None
            assert cfg.model.bev_neck.type == 'BEVResUNet'
            assert cfg.model.bev_encoder.projection == 'official'
            return  # the tiny swap below would drop what makes these configs official
    else:
        assert 'LoadSemanticTargets' not in train_types
    if is_stage2(cfg) or is_control(cfg):
        # stage 2 initialises from the stage-1 config's published checkpoint, same grid
        stage1 = cfg.stage1_config
        stage1_path = osp.join(REPO_ROOT, stage1)
        assert osp.isfile(stage1_path), stage1
        s1 = load(stage1_path)
        assert not is_stage2(s1)
        assert grid_key(s1.bev_grid) == grid
        s1_hook = [h for h in s1.custom_hooks if h['type'] == 'StageCheckpointHook']
        assert len(s1_hook) == 1
        stem = osp.splitext(osp.basename(stage1))[0]
        assert cfg.load_from == f'work_dirs/{stem}/{s1_hook[0].filename}'
        assert 'StageCheckpointHook' not in hooks
    else:
        assert hooks == ['StageCheckpointHook']
        assert cfg.load_from is None

    # ---- model: built on the tiny backbone with this config's grid / post-processing / head
    model = MODELS.build(tiny_swap(cfg))
    h, w = model.bev_size
    assert model.bev_encoder.bev_shape == (h, w) and model.temporal.bev_size == (h, w)
    xb = cfg.bev_grid['xbound']
    assert h == round((xb[1] - xb[0]) / xb[2])
    assert model.postprocess_cfg['nms_kernel'] == kernel
    if is_stage2(cfg):
        assert model.semantic_head.out_layer.out_channels == dim
        assert 'semantic' in model.loss_weighting.names
    else:
        assert model.semantic_head is None and 'semantic' not in model.loss_weighting.names


@pytest.mark.parametrize('path', PAPER, ids=[osp.relpath(p, CONFIG_DIR) for p in PAPER])
def test_paper_recipe(path):
    cfg = load(path)
    stage2 = is_stage2(cfg)
    opt = cfg.optim_wrapper
    assert opt.optimizer.type == 'AdamW' and opt.optimizer.weight_decay == 1e-7
    assert opt.clip_grad == dict(max_norm=5.0, norm_type=2)
    lr, epochs = (3e-5, 40) if stage2 else (3e-4, 70)
    assert opt.optimizer.lr == lr
    assert cfg.train_cfg.max_epochs == epochs
    (sched, ) = cfg.param_scheduler
    assert sched.type == 'OneCycleLR' and sched.eta_max == lr and sched.end == epochs
    assert (sched.pct_start, sched.div_factor, sched.final_div_factor) == (0.05, 3.0, 20.0)
    assert sched.anneal_strategy == 'linear' and sched.convert_to_iter_based
    # effective batch 16 = 2 per GPU x 8 GPUs (tools/dist_train.sh CONFIG 8)
    assert cfg.train_dataloader.batch_size == 2 and cfg.auto_scale_lr.base_batch_size == 16
    # SyncBN under DDP (authors); RNG states checkpointed for an exact --resume
    assert cfg.sync_bn == 'torch' and cfg.default_hooks.rng_state.type == 'RandomStateHook'
    # the paper-size network
    assert cfg.model.backbone.model_name == 'efficientvit_l2'
    # (the authors' 6 declared layers collapse to their one effective layer: configs/official/)
    assert cfg.model.bev_encoder.num_layers == (1 if is_official(path) else 6)


def test_paper_model_builds_with_the_teachers_width():
    """The full-size stage-2 model (once): the semantic head's output is the teacher's 768-d."""
    cfg = load(osp.join(CONFIG_DIR, 'tgrip_clipl14_long.py'))
    init_default_scope('tgrip')
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    assert model.bev_size == (200, 200)
    assert model.semantic_head.out_layer.out_channels == 768
    assert model.semantic_head.in_layer.conv.in_channels == 3 * 128
    assert 'semantic' in model.loss_weighting.names


def test_missing_stage1_checkpoint_is_a_clear_error(tmp_path):
    import sys
    sys.path.insert(0, osp.join(REPO_ROOT, 'tools'))
    try:
        import train as train_tool
    finally:
        sys.path.pop(0)
    cfg_path = osp.join(CONFIG_DIR, 'tgrip_clipb16_short.py')
    args = train_tool.parse_args([cfg_path, '--work-dir', str(tmp_path / 'w')])
    with pytest.raises(FileNotFoundError) as err:
        train_tool.build_cfg(args)
    msg = str(err.value)
    assert 'work_dirs/baseline_short/stage1.pth' in msg and 'configs/baseline_short.py' in msg
    # --resume with nothing to resume keeps the stage-1 initialisation (and so the check)
    args = train_tool.parse_args([cfg_path, '--work-dir', str(tmp_path / 'w'), '--resume'])
    with pytest.raises(FileNotFoundError, match='stage1.pth'):
        train_tool.build_cfg(args)
    # an explicit checkpoint that exists passes
    ckpt = tmp_path / 'stage1.pth'
    ckpt.write_bytes(b'')
    args = train_tool.parse_args([cfg_path, '--work-dir', str(tmp_path / 'w'),
                                  '--cfg-options', f'load_from={ckpt}'])
    cfg = train_tool.build_cfg(args)
    assert cfg.load_from == str(ckpt) and not cfg.resume
