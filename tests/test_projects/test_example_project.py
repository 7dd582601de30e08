"""The example plugin (projects/example_project): a timm teacher added through custom_imports,
without touching tgrip/; its config builds and the teacher pass writes a cache of its width."""
import os.path as osp

import torch
from mmengine.config import Config

from conftest import REPO_ROOT
from tests.fixtures.tools import load_tool
from tgrip.utils import resolve_config_refs

PLUGIN_CFG = osp.join(REPO_ROOT, 'projects', 'example_project', 'configs',
                      'tgrip_timm_teacher_long.py')


def test_plugin_config_builds_and_registers_the_teacher():
    # imports the plugin (custom_imports); the tools' late binding fills head width + transform
    cfg = resolve_config_refs(Config.fromfile(PLUGIN_CFG))
    from tgrip.registry import TEACHERS
    from tgrip.teachers import describe_teacher
    assert 'TimmImageTeacher' in TEACHERS.module_dict
    teacher_cfg = cfg.semantic_teacher.to_dict()
    # _delete_ dropped the open_clip teacher's arguments
    assert teacher_cfg == dict(type='TimmImageTeacher', model_name='resnet18', pretrained=None,
                               init_seed=0)
    desc = describe_teacher(teacher_cfg)
    assert desc['embed_dim'] == 512 and desc['slug'].startswith('timm_resnet18')
    assert cfg.model.semantic_head.out_channels == desc['embed_dim']
    load = [t for t in cfg.train_dataloader.dataset.pipeline if t['type'] == 'LoadSemanticTargets']
    assert len(load) == 1 and load[0]['teacher'] == teacher_cfg
    # everything else comes from the CLIP-B/16 long config
    base = resolve_config_refs(
        Config.fromfile(osp.join(REPO_ROOT, 'configs', 'tgrip_clipb16_long.py')))
    assert base.model.semantic_head.out_channels == 512  # the base's own teacher is untouched
    assert cfg.model.bev_grid == base.model.bev_grid and cfg.load_from == base.load_from

    teacher = TEACHERS.build(dict(teacher_cfg, device='cpu', input_size=32))
    from PIL import Image
    emb = teacher.encode_images([Image.new('RGB', (20, 20), (200, 10, 10))] * 2)
    assert emb.shape == (2, 512) and torch.allclose(emb.norm(dim=1), torch.ones(2), atol=1e-5)


def test_plugin_teacher_pass_on_demo_data(demo_dataroot, tmp_path):
    tool = load_tool('create_semantic_gt')
    cache_root = tmp_path / 'cache'
    opts = [f'semantic_cache.root={cache_root}', 'semantic_teacher.input_size=32']
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        opts.append(f'{loader}.dataset.data_root={demo_dataroot}/')
    summary = tool.main([PLUGIN_CFG, '--workers', '0', '--batch-size', '32', '--device', 'cpu',
                         '--no-progress', '--cfg-options', *opts])
    assert summary['status'] == 'built' and summary['embeddings'] > 0
    assert osp.basename(summary['store']) == 'timm_resnet18_random-seed0_32px'
    from tgrip.teachers import SemanticCache
    cache = SemanticCache(summary['store'])
    assert cache.embed_dim == 512 and cache.num_embeddings == summary['embeddings']
    assert 'TimmImageTeacher' in cache.identity
