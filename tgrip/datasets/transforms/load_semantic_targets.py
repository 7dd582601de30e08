"""The semantic-GT transform: compact teacher targets of the present frame (paper Algorithm 1).

Hand-written (docs/authors_model.md §4). Algorithm 1 paints each instance's teacher
embedding on its BEV cells, 0 elsewhere. The dense (C, H, W) map is never built here (512 x 200 x
200 fp32 is 80 MB per sample); instead an index map into a small per-sample table is emitted and
the loss gathers on the device.
"""
from typing import Optional, Sequence

import numpy as np
from mmcv.transforms import BaseTransform
from mmengine.logging import print_log

from tgrip.registry import TRANSFORMS

__all__ = ['LoadSemanticTargets']

_BACKGROUNDS = ('zeros', 'text')
_MISSING = ('ignore', 'background')


@TRANSFORMS.register_module()
class LoadSemanticTargets(BaseTransform):
    """Teacher embedding targets of the present frame from the semantic cache.

    Runs after :class:`GenerateBEVTargets`; the cells of the index map are exactly the instance
    cells of its present frame, so BEV augmentation and rasterisation are shared with the
    segmentation targets.

    Row ``k >= 1`` of the table is the cached embedding (float32, unit norm) of the k-th instance
    drawn in the present frame that has one (instances in increasing id order). Row 0 is the
    background policy:

    - ``background='zeros'`` (default, the paper's Algorithm 1): a zero row. The loss skips
      zero-norm rows, so background cells are not supervised.
    - ``background='text'`` (the authors): the teacher's normalised text embedding of
      "Empty background with no objects", stored in the cache at build time by the same model
      (the authors took it from another CLIP and did not normalise it).

    A drawn vehicle without an embedding (visibility below the cache's threshold, seen by no
    camera, or an annotation the cache does not hold):

    - ``missing='ignore'`` (default): its cells are index 0 and ``gt_semantic_ignore`` is True
      there, so the semantic loss leaves them out and never calls a vehicle cell "background";
    - ``missing='background'`` (the authors): its cells take row 0 like the background.

    Start-up check (in the constructor, i.e. when the dataset is built, before training): the
    store of ``teacher`` under ``cache_root`` must exist and carry that teacher's identity and
    embedding width, and ``embed_dim`` (the semantic head's width, when given) must equal it;
    otherwise :class:`~tgrip.teachers.TeacherMismatchError` names both. Coverage check (when
    the dataset has read its infos, :meth:`check_coverage`): of the present samples that have
    vehicles, more than ``max_unknown_fraction`` unknown to the cache (a cache built for other
    infos, e.g. only ``--splits val`` when training on train) is an error; more than
    ``warn_unknown_fraction`` a warning. (Vehicles the cache saw but gave no embedding, e.g.
    low visibility, are not "unknown": their samples are in the cache.)

    Required keys:

    - gt_instance (np.ndarray): (T_out, H, W) instance ids (0 = background).
    - gt_ann_tokens (list[list]): per output frame, ``[id - 1]`` -> annotation token or None.
    - output_frames (Sequence[int]): frame offsets of the T_out frames (the present is the index
      of 0). Optional when T_out == 1.

    Added keys:

    - gt_semantic_index: (H, W) int64, 0 = background row, k = row k of the table.
    - gt_semantic_table: (K + 1, D) float32, row 0 = background policy.
    - gt_semantic_ignore: (H, W) bool, True on vehicle cells without an embedding
      (``missing='ignore'``; all False otherwise).

    Args:
        cache_root (str): ``semantic_cache['root']`` of the config (configs leave it unset and
            the tools fill it: :func:`tgrip.utils.resolve_semantic_refs`).
        teacher (dict): the config's ``semantic_teacher`` (identity check; nothing is built;
            filled the same way).
        background (str): ``'zeros'`` | ``'text'``.
        missing (str): ``'ignore'`` | ``'background'``.
        embed_dim (int, optional): the semantic head's output width, checked against the cache.
        max_unknown_fraction (float): see the coverage check. Default 0.5.
        warn_unknown_fraction (float): see the coverage check. Default 0.05.
    """

    def __init__(self,
                 cache_root: Optional[str] = None,
                 teacher: Optional[dict] = None,
                 background: str = 'zeros',
                 missing: str = 'ignore',
                 embed_dim: Optional[int] = None,
                 max_unknown_fraction: float = 0.5,
                 warn_unknown_fraction: float = 0.05):
        from tgrip.teachers import SemanticCache, SemanticCacheError
        if cache_root is None or teacher is None:
            unset = [k for k, v in (('cache_root', cache_root), ('teacher', teacher)) if v is None]
            raise ValueError(f'LoadSemanticTargets: {" and ".join(unset)} not set. Configs leave '
                             'them to the tools, which fill them from the top-level '
                             'semantic_cache / semantic_teacher; a script that builds the '
                             'pipeline itself calls tgrip.utils.resolve_semantic_refs(cfg) '
                             'first')
        if background not in _BACKGROUNDS:
            raise ValueError(f'LoadSemanticTargets: background must be one of {_BACKGROUNDS}, '
                             f'got {background!r}')
        if missing not in _MISSING:
            raise ValueError(f'LoadSemanticTargets: missing must be one of {_MISSING}, got '
                             f'{missing!r}')
        if not 0.0 <= warn_unknown_fraction <= max_unknown_fraction <= 1.0:
            raise ValueError('LoadSemanticTargets: need 0 <= warn_unknown_fraction <= '
                             f'max_unknown_fraction <= 1, got {warn_unknown_fraction}, '
                             f'{max_unknown_fraction}')
        self.max_unknown_fraction = float(max_unknown_fraction)
        self.warn_unknown_fraction = float(warn_unknown_fraction)
        self.cache_root = cache_root
        self.teacher = dict(teacher)
        self.background = background
        self.missing = missing
        self.cache = SemanticCache.from_config(cache_root, self.teacher, embed_dim=embed_dim)
        self.embed_dim = self.cache.embed_dim
        self._background_row = np.zeros(self.embed_dim, dtype=np.float32)
        if background == 'text':
            try:
                self._background_row = self.cache.text_embedding(None)
            except SemanticCacheError as exc:
                raise ValueError(f"LoadSemanticTargets: background='text' needs the background "
                                 f'text embedding in the cache: {exc}') from exc

    def check_coverage(self, sample_tokens: Sequence[str], source: str = '') -> float:
        """Fraction of ``sample_tokens`` (present samples with vehicles, from ``source``) that
        the cache does not hold; raises ValueError above ``max_unknown_fraction``, warns above
        ``warn_unknown_fraction``."""
        tokens = list(sample_tokens)
        if not tokens:
            return 0.0
        unknown = [t for t in tokens if self.cache.sample_rows(t) is None]
        fraction = len(unknown) / len(tokens)
        msg = (f'semantic cache {self.cache.store_dir} holds no entry for {len(unknown)} of the '
               f'{len(tokens)} samples with vehicles of {source or "the dataset"} '
               f'({100 * fraction:.1f} %, e.g. {unknown[:3]}); built from '
               f'{self._cache_sources()}')
        if fraction > self.max_unknown_fraction:
            raise ValueError(
                f'{msg}. Their vehicles would get no semantic target (loss_semantic 0). Build '
                'the cache for these infos: `python tools/create_semantic_gt.py CONFIG --splits '
                'train val` (the same config), or set LoadSemanticTargets.max_unknown_fraction')
        if fraction > self.warn_unknown_fraction:
            print_log(f'LoadSemanticTargets: {msg}', logger='current', level=30)
        return fraction

    def _cache_sources(self) -> str:
        infos = self.cache.manifest.get('infos') or self.cache.manifest.get('sources') or []
        if isinstance(infos, dict):
            infos = list(infos.values())
        paths = [i.get('path', i) if isinstance(i, dict) else i for i in infos]
        return ', '.join(map(str, paths)) or 'unrecorded infos'

    @staticmethod
    def _present_index(results: dict, n_frames: int) -> int:
        frames = results.get('output_frames')
        if frames is None:
            if n_frames == 1:
                return 0
            raise KeyError('LoadSemanticTargets needs results["output_frames"] to find the '
                           'present frame (offset 0)')
        frames = list(frames)
        if 0 not in frames or len(frames) != n_frames:
            raise ValueError(f'LoadSemanticTargets: output_frames {frames} must contain 0 and '
                             f'match gt_instance ({n_frames} frames)')
        return frames.index(0)

    def transform(self, results: dict) -> dict:
        if 'gt_instance' not in results or 'gt_ann_tokens' not in results:
            raise KeyError('LoadSemanticTargets needs gt_instance / gt_ann_tokens: put it after '
                           'GenerateBEVTargets in the pipeline')
        instance = np.asarray(results['gt_instance'])
        if instance.ndim != 3:
            raise ValueError(f'gt_instance must be (T_out, H, W), got {instance.shape}')
        p = self._present_index(results, instance.shape[0])
        present = instance[p].astype(np.int64)
        frame_tokens = list(results['gt_ann_tokens'][p])
        ids = np.unique(present)
        ids = ids[ids > 0]
        if len(ids) and ids[-1] > len(frame_tokens):
            raise ValueError(f'gt_instance id {ids[-1]} has no entry in gt_ann_tokens '
                             f'({len(frame_tokens)} ids) of sample {results.get("token")}')
        emb, found = self.cache.lookup([frame_tokens[i - 1] for i in ids])
        lut = np.zeros(int(ids[-1]) + 1 if len(ids) else 1, dtype=np.int64)
        lut[ids[found]] = np.arange(1, int(found.sum()) + 1)
        index = lut[present]
        if self.missing == 'ignore':
            miss = np.zeros(len(lut), dtype=bool)
            miss[ids[~found]] = True
            ignore = miss[present]
        else:
            ignore = np.zeros(present.shape, dtype=bool)
        table = np.concatenate([self._background_row[None], emb[found]]).astype(np.float32)
        results['gt_semantic_index'] = index
        results['gt_semantic_table'] = table
        results['gt_semantic_ignore'] = ignore
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(cache_root={self.cache_root!r}, teacher='
                f'{self.teacher.get("type")}:{self.teacher.get("model_name")}, background='
                f'{self.background!r}, missing={self.missing!r}, embed_dim={self.embed_dim})')
