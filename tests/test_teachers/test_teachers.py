"""The open_clip teachers: identities without weights, the tiny random model, text / fused cues."""
import os.path as osp
import warnings

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmengine.config import Config
from PIL import Image

from conftest import REPO_ROOT
from tests.fixtures.teacher_fixtures import TINY_TEACHER
from tgrip.registry import TEACHERS
from tgrip.teachers import (CATEGORY_PROMPTS, FusedTeacher, OpenCLIPImageTeacher,
                            OpenCLIPTextTeacher, describe_teacher)

TEACHER_CFGS = osp.join(REPO_ROOT, 'configs', '_base_', 'teachers')
PAPER_TEACHERS = {'clip_b16.py': ('ViT-B-16', 512), 'clip_b32.py': ('ViT-B-32', 512),
                  'clip_l14.py': ('ViT-L-14', 768), 'siglip2_b16.py': ('ViT-B-16-SigLIP2', 768),
                  'tiny.py': ('tgrip-tiny-random', 32)}


@pytest.fixture(scope='module')
def tiny():
    return TEACHERS.build(dict(TINY_TEACHER))


def _crops(n=3, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (20 + 7 * i, 20 + 7 * i, 3), dtype=np.uint8) for i in range(n)]


@pytest.mark.parametrize('name', sorted(PAPER_TEACHERS))
def test_teacher_configs_name_models_and_widths_without_downloading(name):
    cfg = Config.fromfile(osp.join(TEACHER_CFGS, name))
    model, dim = PAPER_TEACHERS[name]
    assert cfg.semantic_teacher.model_name == model
    assert cfg.semantic_cache.dtype == 'float16' and cfg.semantic_cache.root
    desc = describe_teacher(cfg.semantic_teacher.to_dict())  # open_clip tables only
    assert desc['embed_dim'] == dim
    assert model in desc['identity'] and desc['slug'].startswith('image_')
    if name != 'tiny.py':
        tag = 'webli' if 'SigLIP2' in model else 'openai'
        assert f'weights={tag}' in desc['identity']
        # OpenAI CLIP was trained with QuickGELU; SigLIP2 preprocesses with mean/std 0.5
        assert ('+quickgelu' in desc['identity']) == (tag == 'openai')
        if tag == 'webli':
            assert 'squash' in desc['identity'] and 'mean=(0.5000' in desc['identity']


def test_identity_separates_weights_and_preprocessing():
    base = dict(type='OpenCLIPImageTeacher', model_name='ViT-B-16', pretrained='openai')
    ids = {describe_teacher(base)['identity'],
           describe_teacher(dict(base, model_name='ViT-B-32'))['identity'],
           describe_teacher(dict(base, pretrained='laion2b_s34b_b88k'))['identity'],
           describe_teacher(dict(base, type='OpenCLIPTextTeacher'))['identity'],
           describe_teacher(dict(base, type='FusedTeacher'))['identity']}
    assert len(ids) == 5
    # a local file names the tag it is; precision / device are not part of the identity
    local = describe_teacher(dict(base, pretrained='/weights/b16.bin', preprocess_tag='openai',
                                  precision='fp16', device='cuda'))
    assert 'weights=file:b16.bin' in local['identity'] and '+quickgelu' in local['identity']
    with pytest.raises(ValueError, match='preprocess_tag'):
        describe_teacher(dict(base, pretrained='/weights/b16.bin'))  # several tags: say which
    with pytest.raises(ValueError, match='neither a pretrained tag'):
        describe_teacher(dict(base, pretrained='openaii'))
    with pytest.raises(ValueError, match='embeds to 512'):
        describe_teacher(dict(base, embed_dim=768))
    with pytest.raises(ValueError, match='no model'):
        describe_teacher(dict(base, model_name='ViT-B-99'))


def test_missing_local_weights_say_where_to_put_them(tmp_path):
    path = tmp_path / 'nowhere' / 'vit_b16_openai.bin'
    with pytest.raises(FileNotFoundError) as err:
        OpenCLIPImageTeacher('ViT-B-16', str(path), preprocess_tag='openai')
    assert str(path) in str(err.value) and 'Put the open_clip checkpoint' in str(err.value)


def test_tiny_teacher_is_frozen_deterministic_and_normalised(tiny):
    assert tiny.embed_dim == 32 and tiny.needs_crops
    assert tiny.identity == describe_teacher(TINY_TEACHER)['identity']
    assert 'random-init-seed0' in tiny.identity
    assert not tiny.training and not tiny.train().training  # stays in eval mode
    assert all(not p.requires_grad for p in tiny.parameters())
    crops = _crops()
    emb = tiny.encode_images(crops)
    assert emb.shape == (3, 32) and emb.dtype == torch.float32 and not emb.requires_grad
    torch.testing.assert_close(emb.norm(dim=1), torch.ones(3))
    # every process builds the same random weights (the distributed build relies on it)
    again = OpenCLIPImageTeacher('tgrip-tiny-random', None, init_seed=0)
    assert torch.equal(again.encode_images(crops), emb)
    other = OpenCLIPImageTeacher('tgrip-tiny-random', None, init_seed=1)
    assert not torch.allclose(other.encode_images(crops), emb)
    assert other.identity != tiny.identity


def test_encode_images_accepts_pil_arrays_and_uint8_tensors(tiny):
    crops = [c[:20, :20] for c in _crops()]
    from_np = tiny.encode_images(crops)
    from_pil = tiny.encode_images([Image.fromarray(c) for c in crops])
    from_tensor = tiny.encode_images(torch.from_numpy(np.stack(crops)).permute(0, 3, 1, 2))
    assert torch.equal(from_np, from_pil) and torch.equal(from_np, from_tensor)
    # open_clip's own eval transform of the model: 64 px, CLIP mean / std
    pixels = tiny.preprocess_batch(crops)
    assert pixels.shape == (3, 3, 64, 64)
    assert torch.equal(tiny.encode_pixels(pixels), from_np)
    with pytest.raises(ValueError, match='uint8'):
        tiny.encode_images(torch.zeros(1, 3, 8, 8))


def test_text_teacher_embeds_the_category_prompt(tiny):
    text = OpenCLIPTextTeacher('tgrip-tiny-random', None)
    assert not text.needs_crops and text.preprocess is None and text.embed_dim == 32
    cats = ['vehicle.car', 'vehicle.truck', 'vehicle.car', 'vehicle.bus.bendy',
            'vehicle.bus.rigid']
    emb = text.encode_annotations(None, cats)
    assert emb.shape == (5, 32)
    assert torch.equal(emb[0], emb[2]) and torch.equal(emb[3], emb[4])  # one prompt for buses
    assert not torch.allclose(emb[0], emb[1])
    torch.testing.assert_close(emb[0], tiny.encode_texts(['a photo of a car'])[0])
    torch.testing.assert_close(emb.norm(dim=1), torch.ones(5))
    assert set(CATEGORY_PROMPTS) >= set(cats)
    with pytest.raises(KeyError, match='no prompt'):
        text.encode_annotations(None, ['human.pedestrian.adult'])
    custom = OpenCLIPTextTeacher('tgrip-tiny-random', None,
                                 prompts={'vehicle.car': 'a photo of an automobile'})
    assert custom.identity != text.identity and custom.slug != text.slug


def test_fused_teacher_is_the_normalised_mean_of_unit_visual_and_text(tiny):
    fused = FusedTeacher('tgrip-tiny-random', None)
    crops = _crops(2)
    cats = ['vehicle.car', 'vehicle.truck']
    out = fused.encode_annotations(fused.preprocess_batch(crops), cats)
    v = tiny.encode_images(crops)
    t = tiny.encode_texts([CATEGORY_PROMPTS[c] for c in cats])
    expected = F.normalize((F.normalize(v, dim=-1) + F.normalize(t, dim=-1)) / 2, dim=-1)
    torch.testing.assert_close(out, expected)
    with pytest.raises(ValueError, match='needs the crops'):
        fused.encode_annotations(None, cats)


def test_fp16_on_cpu_falls_back_to_fp32():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        teacher = OpenCLIPImageTeacher('tgrip-tiny-random', None, precision='fp16',
                                       device='cpu')
    assert teacher.precision == 'fp32' and any('fp16' in str(w.message) for w in caught)
    with pytest.raises(ValueError, match='precision'):
        OpenCLIPImageTeacher('tgrip-tiny-random', None, precision='int8')
