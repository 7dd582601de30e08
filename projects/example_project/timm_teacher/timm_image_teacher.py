"""A timm image classifier's pooled features as the semantic teacher of TGRIP.

This file lives outside ``tgrip/`` on purpose: a config pulls it in with
``custom_imports = dict(imports=['projects.example_project.timm_teacher'])`` and the class
registers itself in tgrip's ``TEACHERS`` registry, so ``tools/create_semantic_gt.py``, the
semantic-GT transform and the model config find it by name, like the built-in open_clip teachers.

It has an image tower only (no text tower): the text table of the cache stays empty, and the
similarity maps of ``tools/visualize.py`` are not available with it.
"""
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor

from tgrip.registry import TEACHERS
from tgrip.teachers import BaseSemanticTeacher, teacher_slug

__all__ = ['TimmImageTeacher']


class _SquareCropToTensor:
    """One square PIL crop -> (3, S, S) float tensor normalised by ``mean`` / ``std``.

    A plain class (not a lambda) so DataLoader workers can pickle it.
    """

    def __init__(self, size: int, mean: Sequence[float], std: Sequence[float],
                 interpolation: str = 'bicubic'):
        self.size = int(size)
        self.mean = torch.tensor(mean, dtype=torch.float32).view(3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32).view(3, 1, 1)
        self.interpolation = interpolation

    def __call__(self, img) -> Tensor:
        import numpy as np
        from PIL import Image
        resample = dict(bicubic=Image.BICUBIC, bilinear=Image.BILINEAR,
                        nearest=Image.NEAREST).get(self.interpolation, Image.BICUBIC)
        img = img.convert('RGB').resize((self.size, self.size), resample)
        x = torch.from_numpy(np.asarray(img, dtype=np.float32).copy()).permute(2, 0, 1) / 255.0
        return (x - self.mean) / self.std


def _data_config(model_name: str) -> Tuple[dict, int]:
    """timm's preprocessing defaults and the pooled feature width, with no weights (meta)."""
    import timm
    with torch.device('meta'):
        model = timm.create_model(model_name, pretrained=False, num_classes=0)
        data_cfg = timm.data.resolve_model_data_config(model)
        size = data_cfg['input_size'][-1]
        dim = int(model(torch.empty((1, 3, size, size))).shape[-1])
    return data_cfg, dim


@TEACHERS.register_module()
class TimmImageTeacher(BaseSemanticTeacher):
    """Pooled features (``num_classes=0``) of a timm model, L2-normalised, as teacher embeddings.

    Args:
        model_name (str): a timm architecture, e.g. ``'resnet18'`` (512-d).
        pretrained (str | bool | None): None / False: random init seeded by ``init_seed`` (offline;
            carries no semantics, for tests and plumbing only); True: timm's default weights
            (needs the Hugging Face cache); a path: a local timm state dict.
        embed_dim (int, optional): the width the config expects; must equal the model's.
        input_size (int, optional): square crop side; default: the model's (timm data config).
        init_seed (int): seed of the random init.
        device (str, optional): default: the available accelerator, else the CPU.
    """

    KIND = 'timm'

    def __init__(self, model_name: str = 'resnet18', pretrained=None,
                 embed_dim: Optional[int] = None, input_size: Optional[int] = None,
                 init_seed: int = 0, device: Optional[str] = None):
        super().__init__()
        import timm
        self._described = self.describe(model_name=model_name, pretrained=pretrained,
                                        embed_dim=embed_dim, input_size=input_size,
                                        init_seed=init_seed, device=device)
        spec = self._described['spec']
        if device is None:
            from mmengine.device import get_device
            device = get_device()
        path = pretrained if isinstance(pretrained, str) else None
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(init_seed))
            self.model = timm.create_model(model_name, pretrained=pretrained is True,
                                           num_classes=0)
        if path is not None:
            from tgrip.utils.checkpoint import load_weights_file
            state = load_weights_file(path)  # weights-only: cannot run code
            self.model.load_state_dict(state.get('state_dict', state), strict=False)
        self.model.to(torch.device(device)).eval().requires_grad_(False)
        self.model_name = model_name
        self._preprocess = _SquareCropToTensor(spec['size'], spec['mean'], spec['std'],
                                               spec['interpolation'])

    @classmethod
    def describe(cls, model_name: str = 'resnet18', pretrained=None,
                 embed_dim: Optional[int] = None, input_size: Optional[int] = None,
                 init_seed: int = 0, device: Optional[str] = None) -> dict:
        data_cfg, dim = _data_config(model_name)
        if embed_dim is not None and int(embed_dim) != dim:
            raise ValueError(f'{cls.__name__}: the config says embed_dim={embed_dim} but timm '
                             f'model {model_name} gives {dim}-d pooled features')
        size = int(input_size or data_cfg['input_size'][-1])
        if pretrained is None or pretrained is False:
            weights = f'random-seed{int(init_seed)}'
        elif pretrained is True:
            weights = 'timm-default'
        else:
            import os.path as osp
            weights = f'file:{osp.basename(str(pretrained))}'
        mean, std = tuple(data_cfg['mean']), tuple(data_cfg['std'])
        fmt = lambda v: '(' + ','.join(f'{x:.4f}' for x in v) + ')'  # noqa: E731
        identity = (f'{cls.__name__}(model={model_name}, weights={weights}, preprocess={size}px '
                    f'square {data_cfg["interpolation"]} mean={fmt(mean)} std={fmt(std)})')
        slug = teacher_slug(cls.KIND, model_name, weights.replace('file:', 'file-'), f'{size}px')
        return dict(identity=identity, embed_dim=dim, slug=slug,
                    spec=dict(size=size, mean=mean, std=std,
                              interpolation=data_cfg['interpolation']))

    @property
    def preprocess(self):
        return self._preprocess

    @property
    def pad_fill(self):
        return tuple(int(round(255 * m)) for m in self._described['spec']['mean'])

    @torch.no_grad()
    def encode_pixels(self, pixels: Tensor) -> Tensor:
        if pixels.dim() != 4 or pixels.shape[1] != 3:
            raise ValueError(f'encode_pixels expects (B, 3, S, S), got {tuple(pixels.shape)}')
        feats = self.model(pixels.to(self.device, torch.float32))
        return F.normalize(feats.float(), dim=-1)
