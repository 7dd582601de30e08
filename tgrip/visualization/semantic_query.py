"""Helpers shared by ``tools/visualize.py``, ``tools/query_bev.py`` and the visualisation hook:
the semantic head's features of a batch and text-prompt embeddings from the config's teacher (its
text tower)."""
import warnings
from typing import Dict, List, Optional, Sequence

import torch
from mmengine.model import is_model_wrapper

__all__ = ['prompt_texts', 'build_text_teacher', 'prompt_embeddings', 'semantic_features',
           'present_cameras', 'semantic_target_transform', 'add_semantic_targets']


def prompt_texts(prompts: Sequence[str], teacher=None) -> List[str]:
    """The texts to embed for user prompts.

    A prompt of several words is used as given. A single word that names one of the teacher's
    classes (``teacher.prompts``: category -> prompt, named as by
    :func:`tgrip.teachers.prompts.class_names_of_prompts`, e.g. "bus", "police") becomes that
    class's own prompt, so the picture queries exactly what the targets were made of; any other
    word goes into the teacher's ``PROMPT_TEMPLATE`` (default the CLIP template "a photo of a
    {noun}"; the sentence-encoder teacher uses "a {noun}").
    """
    from tgrip.teachers.prompts import class_names_of_prompts
    by_name = {}
    mapping = getattr(teacher, 'prompts', None)
    if mapping:
        by_name = {name: prompt for prompt, name in class_names_of_prompts(dict(mapping)).items()}
    template = getattr(teacher, 'PROMPT_TEMPLATE', 'a photo of {article} {noun}')
    out = []
    for p in prompts:
        p = str(p).strip()
        if ' ' in p:
            out.append(p)
        elif p in by_name:
            out.append(by_name[p])
        else:
            article = 'an' if p[:1].lower() in 'aeiou' else 'a'
            out.append(template.format(article=article, noun=p))
    return out


def build_text_teacher(teacher_cfg: Optional[dict], device: str = 'cpu'):
    """The config's ``semantic_teacher`` built on ``device`` (for its text tower), or None."""
    if not teacher_cfg:
        return None
    from tgrip.registry import TEACHERS
    cfg = dict(teacher_cfg)
    cfg['device'] = device
    try:
        return TEACHERS.build(cfg)
    except TypeError:  # a teacher without a device argument
        cfg.pop('device')
        return TEACHERS.build(cfg)


def prompt_embeddings(teacher_cfg: Optional[dict], prompts: Sequence[str],
                      device: str = 'cpu') -> Dict[str, torch.Tensor]:
    """``{prompt: (D,) unit text embedding}`` from the teacher's text tower (built on ``device``;
    {} when there is no teacher, no prompt, or the teacher has no text tower). The texts are
    :func:`prompt_texts` of the prompts."""
    if not teacher_cfg or not prompts:
        return {}
    teacher = build_text_teacher(teacher_cfg, device)
    try:
        emb = teacher.encode_texts(prompt_texts(prompts, teacher)).float().cpu()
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
