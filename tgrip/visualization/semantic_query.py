"""Helpers shared by ``tools/visualize.py`` and the visualisation hook: the semantic head's
features of a batch and text-prompt embeddings from the config's teacher (its text tower)."""
import warnings
from typing import Dict, List, Optional, Sequence

import torch
from mmengine.model import is_model_wrapper

__all__ = ['prompt_texts', 'prompt_embeddings', 'semantic_features', 'present_cameras',
           'semantic_target_transform', 'add_semantic_targets']


def prompt_texts(prompts: Sequence[str]) -> List[str]:
    """Short class names become the CLIP template ("truck" -> "a photo of a truck"); a prompt of
    several words is used as given."""
    out = []
    for p in prompts:
        p = str(p).strip()
        if ' ' in p:
            out.append(p)
        else:
            article = 'an' if p[:1].lower() in 'aeiou' else 'a'
            out.append(f'a photo of {article} {p}')
    return out


def prompt_embeddings(teacher_cfg: Optional[dict], prompts: Sequence[str],
                      device: str = 'cpu') -> Dict[str, torch.Tensor]:
    """``{prompt: (D,) unit text embedding}`` from the teacher's text tower (built on ``device``;
    {} when there is no teacher, no prompt, or the teacher has no text tower)."""
    if not teacher_cfg or not prompts:
        return {}
    from tgrip.registry import TEACHERS
    cfg = dict(teacher_cfg)
    cfg['device'] = device
    try:
        teacher = TEACHERS.build(cfg)
    except TypeError:  # a teacher without a device argument
        cfg.pop('device')
        teacher = TEACHERS.build(cfg)
    texts = prompt_texts(prompts)
    try:
        emb = teacher.encode_texts(texts).float().cpu()
    except NotImplementedError:
        return {}
    return {p: e for p, e in zip(prompts, emb)}


@torch.no_grad()
def semantic_features(model, data_batch: dict) -> Optional[torch.Tensor]:
    """(B, D, H, W) present-frame semantic features of a collated batch, or None when the model
    has no semantic head (runs the preprocessor and one forward in eval mode)."""
    if is_model_wrapper(model):
        model = model.module
    if getattr(model, 'semantic_head', None) is None:
        return None
    data = model.data_preprocessor(data_batch, False)
    out = model._forward(data['inputs'], data.get('data_samples'), with_semantic=True)
    return out['semantic'].float().cpu()


def present_cameras(imgs, data_sample) -> torch.Tensor:
    """(T_in, N, 3, H, W) input images of one window -> the present frame's (N, 3, H, W)."""
    frames = list(data_sample.metainfo.get('input_frames', [0]))
    index = frames.index(0) if 0 in frames else len(frames) - 1
    return imgs[index]


def _pipeline_of(dataset_cfg):
    """The pipeline list of a dataset config (through dataset wrappers), or None."""
    while isinstance(dataset_cfg, dict):
        if dataset_cfg.get('pipeline') is not None:
            return dataset_cfg['pipeline']
        dataset_cfg = dataset_cfg.get('dataset')
    return None


def semantic_target_transform(cfg) -> Optional[dict]:
    """The ``LoadSemanticTargets`` entry of the config's train pipeline (a copy), or None."""
    loader = cfg.get('train_dataloader') or {}
    for step in _pipeline_of(loader.get('dataset')) or []:
        if step.get('type') in ('LoadSemanticTargets', 'tgrip.LoadSemanticTargets'):
            return dict(step)
    return None


def add_semantic_targets(cfg, check: bool = True) -> bool:
    """Put the train pipeline's ``LoadSemanticTargets`` into the test pipeline (before
    ``PackBEVInputs``) so the pictures can show the teacher target beside the prediction.

    Changes ``cfg.test_dataloader.dataset`` in place and returns True; returns False and changes
    nothing when the config has no such transform, the test pipeline already has one, or
    (``check``) its semantic cache cannot be opened (a warning names why).
    """
    step = semantic_target_transform(cfg)
    pipeline = _pipeline_of(cfg.test_dataloader.get('dataset'))
    if step is None or pipeline is None:
        return False
    types = [p.get('type') for p in pipeline]
    if 'LoadSemanticTargets' in types:
        return False
    if check:
        from tgrip.registry import TRANSFORMS
        from tgrip.teachers import SemanticCacheError
        try:
            TRANSFORMS.build(step)  # opens the cache and checks the teacher identity
        except SemanticCacheError as exc:
            warnings.warn(f'no teacher targets in the pictures: {exc}')
            return False
    at = types.index('PackBEVInputs') if 'PackBEVInputs' in types else len(pipeline)
    pipeline.insert(at, step)
    return True
