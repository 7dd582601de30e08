"""How well the semantic head learned its teacher, and whether text prompts find their class.

Three groups of numbers over the present frame of every evaluated window (pooled over cells, as
the IoU of :class:`BEVInstanceMetric`: counts are summed over windows, ratios taken at the end):

- ``sem/cos``: mean cosine similarity between the predicted embedding and the teacher target on
  the vehicle cells that have a target (``gt_semantic_index > 0`` and not ignored).
- ``sem/top1``, ``sem/top1_<class>``, ``sem/top1_mean``: each vehicle cell is given the class
  whose prompt embedding is nearest (cosine) to the predicted embedding; accuracy against the
  cell's GT category, pooled over all vehicle cells, per class, and the mean over the classes
  present. ``sem/chance`` = 1 / (number of class prompts) is what guessing gets per class.
- ``sem/iou_<class>``, ``sem/iou_mean``: the cells whose predicted embedding has a cosine above
  ``threshold`` with the class prompt, against the GT cells of that class (IoU, pooled).

The class prompts and their embeddings are the ones stored with the semantic cache by the same
teacher (``text_embeddings.npy`` and the manifest's category -> prompt map), so nothing is
built here; categories that share a prompt (both buses) form one class. Hand-written: mmengine
has no metric of this kind.

Needs from each data sample: ``pred_semantic`` (D, H, W) (``model.test_cfg=dict(semantic=True)``
makes :meth:`TGRIP.predict` run the semantic head), ``gt_instance`` (T_out, H, W),
``gt_semantic_index`` / ``gt_semantic_table`` / ``gt_semantic_ignore`` (``LoadSemanticTargets``
in the test pipeline) and the meta ``gt_instance_categories`` and ``output_frames``.
"""
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from tgrip.registry import METRICS
from tgrip.teachers.prompts import class_names_of_prompts

__all__ = ['BEVSemanticMetric']

_CELLS = ('vehicle', 'target')
_SUMS = ('cos_sum', 'cos_cells', 'correct', 'total', 'inter', 'union')


def _get(sample: Any, key: str, default: Any = None) -> Any:
    """A field or meta key of a BEVDataSample or of its ``to_dict()``."""
    if isinstance(sample, dict):
        if key in sample:
            return sample[key]
        return sample.get('metainfo', {}).get(key, default)
    return sample.get(key) if key in sample else default


@METRICS.register_module()
class BEVSemanticMetric(BaseMetric):
    """Semantic-head metrics: target cosine, nearest-prompt top-1, per-prompt IoU.

    Args:
        cache_root (str): ``semantic_cache['root']`` (configs leave it unset; the tools fill it,
            :func:`tgrip.utils.resolve_semantic_refs`).
        teacher (dict): the config's ``semantic_teacher`` (filled the same way; only its
            identity is used, to open its store and read the class prompt embeddings).
        embed_dim (int, optional): the semantic head's width, checked against the cache.
        threshold (float): cosine above which a cell counts as showing a prompt, for the IoU.
        cells (str): cells of the top-1 accuracy: ``'vehicle'`` (default: every present-frame
            vehicle cell whose category has a prompt) or ``'target'`` (only those with a teacher
            target, i.e. the cells the semantic loss saw).
        collect_device (str): see :class:`mmengine.evaluator.BaseMetric`.
        prefix (str, optional): key prefix, default ``'sem'``.
    """

    default_prefix = 'sem'

    def __init__(self,
                 cache_root: Optional[str] = None,
                 teacher: Optional[dict] = None,
                 embed_dim: Optional[int] = None,
                 threshold: float = 0.5,
                 cells: str = 'vehicle',
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        from tgrip.teachers import SemanticCache
        if cache_root is None or teacher is None:
            unset = [k for k, v in (('cache_root', cache_root), ('teacher', teacher)) if v is None]
            raise ValueError(f'BEVSemanticMetric: {" and ".join(unset)} not set. Configs leave '
                             'them to the tools, which fill them from the top-level '
                             'semantic_cache / semantic_teacher (tgrip.utils.'
                             'resolve_semantic_refs)')
        if cells not in _CELLS:
            raise ValueError(f'BEVSemanticMetric: cells must be one of {_CELLS}, got {cells!r}')
        if not -1.0 <= float(threshold) <= 1.0:
            raise ValueError(f'BEVSemanticMetric: threshold is a cosine in [-1, 1], got '
                             f'{threshold}')
        self.threshold = float(threshold)
        self.cells = cells
        cache = SemanticCache.from_config(cache_root, dict(teacher), embed_dim=embed_dim)
        text = cache.manifest.get('text', {})
        categories = dict(text.get('categories') or {})
        if not categories or not cache.text_prompts:
            raise ValueError(f'BEVSemanticMetric: the semantic cache {cache.store_dir} has no '
                             'class prompt embeddings (its teacher has no text tower)')
        names = class_names_of_prompts(categories)
        self.prompts: List[str] = list(names)  # one class per distinct prompt
        self.class_names: List[str] = [names[p] for p in self.prompts]
        self.category_class = {c: self.prompts.index(p) for c, p in categories.items()}
        self.prompt_embeddings = F.normalize(torch.as_tensor(
            np.stack([cache.text_embedding(p) for p in self.prompts])), dim=-1)  # (K, D)

    # ------------------------------------------------------------------ per window
    def _class_map(self, sample) -> np.ndarray:
        """(H, W) class index of every present-frame GT vehicle cell, -1 elsewhere."""
        inst = torch.as_tensor(_get(sample, 'gt_instance'))
        if inst.dim() == 2:
            inst = inst[None]
        frames = list(_get(sample, 'output_frames', None) or range(inst.shape[0]))
        present = inst[frames.index(0) if 0 in frames else 0].cpu().numpy().astype(np.int64)
        cats = _get(sample, 'gt_instance_categories')
        if cats is None:
            raise KeyError('BEVSemanticMetric: data samples need the meta key '
                           '"gt_instance_categories" (GenerateBEVTargets + PackBEVInputs)')
        lut = np.full(len(cats) + 1, -1, dtype=np.int64)
        for i, cat in enumerate(cats):
            lut[i + 1] = self.category_class.get(cat, -1)
        if present.max(initial=0) >= len(lut):
            raise ValueError(f'BEVSemanticMetric: gt_instance id {present.max()} has no category '
                             f'(sample {_get(sample, "token")})')
        return lut[present]

    def process(self, data_batch: Any, data_samples: Sequence[Any]) -> None:
        k = len(self.prompts)
        for sample in data_samples:
            pred = _get(sample, 'pred_semantic')
            if pred is None:
                raise KeyError('BEVSemanticMetric: data samples have no "pred_semantic"; set '
                               'model.test_cfg=dict(semantic=True) so that predict runs the '
                               'semantic head (the model needs one)')
            for key in ('gt_semantic_index', 'gt_semantic_table'):
                if _get(sample, key) is None:
                    raise KeyError(f'BEVSemanticMetric: data samples have no {key!r}; add '
                                   'LoadSemanticTargets to the test pipeline')
            pred = torch.as_tensor(pred).detach().float().cpu()  # (D, H, W)
            zero = pred.norm(dim=0).reshape(-1) == 0  # no direction: no nearest prompt
            pred = F.normalize(pred, dim=0)
            d, h, w = pred.shape
            if d != self.prompt_embeddings.shape[1]:
                raise ValueError(f'BEVSemanticMetric: pred_semantic has {d} channels, the '
                                 f'teacher embeds to {self.prompt_embeddings.shape[1]}')
            flat = pred.reshape(d, h * w)
            index = torch.as_tensor(_get(sample, 'gt_semantic_index')).long().cpu().reshape(-1)
            table = F.normalize(torch.as_tensor(_get(sample, 'gt_semantic_table')).float().cpu(),
                                dim=-1)
            ignore = _get(sample, 'gt_semantic_ignore')
            ignore = torch.zeros_like(index, dtype=torch.bool) if ignore is None else \
                torch.as_tensor(ignore).bool().cpu().reshape(-1)
            has_target = (index > 0) & ~ignore
            cos = (table[index[has_target]] * flat[:, has_target].T).sum(-1)

            cls = torch.as_tensor(self._class_map(sample)).reshape(-1)
            if cls.numel() != h * w:
                raise ValueError(f'BEVSemanticMetric: gt_instance grid {tuple(cls.shape)} vs '
                                 f'pred_semantic {(h, w)}')
            sims = self.prompt_embeddings @ flat  # (K, HW)
            scored = cls >= 0
            if self.cells == 'target':
                scored = scored & has_target
            nearest = torch.where(zero[scored], -1, sims[:, scored].argmax(0))
            truth = cls[scored]
            total = torch.bincount(truth, minlength=k)
            correct = torch.bincount(truth[nearest == truth], minlength=k)
            shown = sims > self.threshold  # (K, HW)
            gt = cls.unsqueeze(0) == torch.arange(k).unsqueeze(1)  # (K, HW)
            self.results.append(dict(
                key=str(_get(sample, 'token') or _get(sample, 'sample_idx')),
                cos_sum=float(cos.sum()), cos_cells=int(has_target.sum()),
                correct=correct.numpy(), total=total.numpy(),
                inter=(shown & gt).sum(1).numpy(), union=(shown | gt).sum(1).numpy()))

    # ------------------------------------------------------------------ totals
    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        k = len(self.prompts)
        sums = dict(cos_sum=0.0, cos_cells=0, correct=np.zeros(k, np.int64),
                    total=np.zeros(k, np.int64), inter=np.zeros(k, np.int64),
                    union=np.zeros(k, np.int64))
        seen = set()
        for res in results:
            if res['key'] in seen:  # DDP samplers repeat windows to fill the last round
                continue
            seen.add(res['key'])
            for name in _SUMS:
                sums[name] = sums[name] + res[name]
        total, correct = sums['total'], sums['correct']
        present = total > 0
        out = dict(cos=sums['cos_sum'] / max(sums['cos_cells'], 1),
                   top1=float(correct.sum() / max(int(total.sum()), 1)),
                   top1_mean=float((correct[present] / total[present]).mean())
                   if present.any() else 0.0,
                   chance=1.0 / k)
        for i, name in enumerate(self.class_names):
            if present[i]:
                out[f'top1_{name}'] = float(correct[i] / total[i])
            if sums['union'][i]:
                if present[i] or sums['inter'][i]:
                    out[f'iou_{name}'] = float(sums['inter'][i] / sums['union'][i])
        out['iou_mean'] = float(np.mean([out[f'iou_{n}'] for i, n in enumerate(self.class_names)
                                         if present[i]])) if present.any() else 0.0
        out['iou_threshold'] = self.threshold
        out['num_cells'] = float(total.sum())
        rows = ', '.join(f'{self.class_names[i]} {int(total[i])}' for i in np.flatnonzero(present))
        print_log(f'BEVSemanticMetric over {len(seen)} windows: vehicle cells per class: {rows}; '
                  f'{sums["cos_cells"]} cells with a target; top-1 over {self.cells} cells, '
                  f'{k} class prompts {self.prompts}; IoU at cosine > {self.threshold}',
                  logger='current')
        return out
