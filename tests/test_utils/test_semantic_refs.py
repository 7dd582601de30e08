"""Late binding of the teacher (tgrip/utils/semantic_refs.py): a teacher swapped by a child
config or by --cfg-options reaches the semantic head and the semantic-GT transform."""
import os.path as osp

import pytest
from mmengine.config import Config

from conftest import REPO_ROOT
from tgrip.datasets.transforms import LoadSemanticTargets
from tgrip.utils import resolve_semantic_refs

CONFIGS = osp.join(REPO_ROOT, 'configs')


def semantic_step(cfg):
    (step, ) = [t for t in cfg.train_dataloader.dataset.pipeline
                if t['type'] == 'LoadSemanticTargets']
    return step


def test_cfg_options_reach_head_and_transform():
    cfg = Config.fromfile(osp.join(CONFIGS, 'tgrip_clipb16_long.py'))
    # as the files leave them: unset until a tool resolves them
    assert cfg.model.semantic_head.get('out_channels') is None
    assert semantic_step(cfg).get('teacher') is None
    cfg.merge_from_dict({'semantic_teacher.model_name': 'ViT-L-14',
                         'semantic_cache.root': 'elsewhere/cache'})
    resolve_semantic_refs(cfg)
    step = semantic_step(cfg)
    # the width follows the teacher's describe() (open_clip's ViT-L-14: 768)
    assert cfg.model.semantic_head.out_channels == 768 == step['embed_dim']
    assert step['teacher'] == dict(type='OpenCLIPImageTeacher', model_name='ViT-L-14',
                                   pretrained='openai')
    assert step['cache_root'] == 'elsewhere/cache'


def test_child_config_rebinding_the_teacher():
    """The cue ablation only re-binds semantic_teacher.type; the transform checks the cache
    against that teacher, not the image teacher of its base."""
    path = osp.join(CONFIGS, 'ablations', 'cue', 'tgrip_clipb16_long_text.py')
    cfg = resolve_semantic_refs(Config.fromfile(path))
    teacher = semantic_step(cfg)['teacher']
    assert teacher['type'] == 'OpenCLIPTextTeacher' and teacher['model_name'] == 'ViT-B-16'
    short = resolve_semantic_refs(Config.fromfile(
        osp.join(CONFIGS, 'ablations', 'teacher', 'tgrip_siglip2b16_short.py')))
    assert short.model.semantic_head.out_channels == 768
    assert semantic_step(short)['teacher']['model_name'] == 'ViT-B-16-SigLIP2'


def test_explicit_values_are_kept_and_missing_ones_are_named():
    cfg = Config(dict(
        semantic_teacher=dict(type='OpenCLIPImageTeacher', model_name='m', embed_dim=16),
        semantic_cache=dict(root='r'),
        model=dict(semantic_head=dict(type='SemanticHead', out_channels=8)),
        train_dataloader=dict(dataset=dict(pipeline=[
            dict(type='LoadSemanticTargets', cache_root='mine'),
            dict(type='PackBEVInputs')]))))
    resolve_semantic_refs(cfg)
    step = semantic_step(cfg)
    assert cfg.model.semantic_head.out_channels == 8 and step['embed_dim'] == 8
    assert step['cache_root'] == 'mine' and step['teacher']['model_name'] == 'm'

    with pytest.raises(KeyError, match='semantic_teacher'):
        resolve_semantic_refs(Config(dict(model=dict(semantic_head=dict(type='SemanticHead')))))
    with pytest.raises(KeyError, match='semantic_cache.root'):
        resolve_semantic_refs(Config(dict(
            semantic_teacher=dict(embed_dim=4),
            train_dataloader=dict(dataset=dict(pipeline=[dict(type='LoadSemanticTargets')])))))
    # a baseline (no head, no transform) is left alone
    base = Config.fromfile(osp.join(CONFIGS, 'baseline_long.py'))
    before = base.to_dict()
    assert resolve_semantic_refs(base).to_dict() == before


def test_unresolved_transform_is_a_clear_error():
    with pytest.raises(ValueError, match='resolve_semantic_refs'):
        LoadSemanticTargets()


def test_semantic_metric_threshold_comes_from_the_teacher_config():
    """The stage-2 recipe's BEVSemanticMetric leaves threshold unset; it follows the teacher's
    semantic_iou_threshold, also when a child re-binds it, and a missing one is named."""
    def metric(cfg):
        (m, ) = [e for e in cfg.test_evaluator if e['type'] == 'BEVSemanticMetric']
        return m
    cfg = Config.fromfile(osp.join(CONFIGS, 'tgrip_clipl14_long.py'))
    assert metric(cfg)['threshold'] is None
    assert metric(resolve_semantic_refs(cfg))['threshold'] == cfg.semantic_iou_threshold == 0.25
    text = resolve_semantic_refs(Config.fromfile(
        osp.join(CONFIGS, 'ablations', 'cue', 'tgrip_clipb16_long_text.py')))
    assert metric(text)['threshold'] == 0.9
    cfg = Config.fromfile(osp.join(CONFIGS, 'tgrip_clipb16_short.py'))
    cfg.semantic_iou_threshold = None
    with pytest.raises(KeyError, match='semantic_iou_threshold'):
        resolve_semantic_refs(cfg)
