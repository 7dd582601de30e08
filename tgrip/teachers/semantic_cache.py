"""Read side of the semantic embedding cache: annotation token -> teacher embedding, memory-mapped.

Layout of one store (one per teacher, ``<semantic_cache.root>/<teacher slug>/``), written by
:class:`~tgrip.teachers.semantic_cache_writer.SemanticCacheWriter`
(``tools/create_semantic_gt.py``)::

    manifest.json           the commit point: format, status, teacher identity, embed_dim, dtype,
                            build parameters, the infos it was built from (sha256 + samples;
                            the path for information: a moved dataroot keeps its cache), the
                            shards it merged, counts, and every data file's size and sha256
    embeddings.npy          (N, D) float16: one L2-normalised embedding per annotation, rows
                            grouped by sample in infos order
    ann_tokens.npy          (N,) bytes: the annotation token of each row
    ann_sorted.npy          (N,) bytes: the same tokens sorted, with
    ann_sorted_rows.npy     (N,) int64: their rows (binary search, no dict to build or pickle)
    sample_tokens.npy       (S,) bytes: samples in build order; rows of sample i are
    sample_offsets.npy      (S + 1,) int64: [offsets[i], offsets[i + 1])
    sample_sorted.npy / sample_sorted_idx.npy   sorted sample tokens -> index i
    text_embeddings.npy     (P, D) float16: row 0 the background prompt, then the category
                            prompts (``manifest['text']``), from the same model's text tower
    excluded.json           annotations that got no embedding, with the reason
    build_info.json         timings and encode settings (informative; not part of the data)

Only a store whose manifest says ``status: complete`` is opened; files are checked against the
sizes in the manifest. Nothing half-written can be read: every file is written to a temporary
name and renamed, and the manifest is renamed last. A store is only ever opened read-only; the
arrays are memory-mapped lazily in each process (DataLoader workers included) and dropped when the
object is pickled.
"""
import json
import os
import os.path as osp
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .base_teacher import describe_teacher

__all__ = ['SemanticCache', 'SemanticCacheError', 'SemanticCacheNotFoundError',
           'TeacherMismatchError', 'MANIFEST', 'FORMAT', 'DATA_FILES']

MANIFEST = 'manifest.json'
FORMAT = 'tgrip-semantic-cache/1'
DATA_FILES = ('embeddings.npy', 'ann_tokens.npy', 'ann_sorted.npy', 'ann_sorted_rows.npy',
              'sample_tokens.npy', 'sample_offsets.npy', 'sample_sorted.npy',
              'sample_sorted_idx.npy', 'text_embeddings.npy', 'excluded.json')
_ARRAYS = DATA_FILES[:-1]


class SemanticCacheError(RuntimeError):
    """A semantic cache that cannot be used (incomplete, corrupt, of another format)."""


class SemanticCacheNotFoundError(SemanticCacheError, FileNotFoundError):
    """No store for the configured teacher."""


class TeacherMismatchError(SemanticCacheError, ValueError):
    """The cache was built by another teacher (identity or embedding width) than the config's."""


def read_manifest(store_dir: str) -> Optional[dict]:
    """The manifest of a store, or None if there is none."""
    path = osp.join(store_dir, MANIFEST)
    if not osp.isfile(path):
        return None
    with open(path, 'r', encoding='utf-8') as f:
        return json.load(f)


def _encode_tokens(tokens: Sequence, width: int) -> Tuple[np.ndarray, np.ndarray]:
    """Query tokens as fixed-width bytes, and which of them can exist in the store."""
    ok = np.zeros(len(tokens), dtype=bool)
    enc = []
    for i, tok in enumerate(tokens):
        if isinstance(tok, str) and 0 < len(tok) <= width and tok.isascii():
            ok[i] = True
            enc.append(tok.encode('ascii'))
        else:
            enc.append(b'')
    return np.array(enc, dtype=f'S{max(width, 1)}'), ok


class SemanticCache:
    """Memory-mapped embeddings of one teacher's store.

    Args:
        store_dir (str): the store folder (``<root>/<teacher slug>``).

    Example::

        cache = SemanticCache.from_config('data/nuscenes/semantic_cache', semantic_teacher)
        emb, found = cache.lookup(['ann-token-1', 'ann-token-2'])   # (2, D) float32, (2,) bool
    """

    def __init__(self, store_dir: str):
        self.store_dir = osp.abspath(store_dir)
        manifest = read_manifest(self.store_dir)
        if manifest is None:
            raise SemanticCacheNotFoundError(
                f'no semantic cache at {self.store_dir} (no {MANIFEST}); build it with '
                '`python tools/create_semantic_gt.py CONFIG`')
        if manifest.get('format') != FORMAT:
            raise SemanticCacheError(f'{self.store_dir}: format {manifest.get("format")!r} is not '
                                     f'{FORMAT!r}; rebuild it with tools/create_semantic_gt.py')
        if manifest.get('status') != 'complete':
            raise SemanticCacheError(
                f'the semantic cache at {self.store_dir} is incomplete (status '
                f'{manifest.get("status")!r}): its build was interrupted. Rerun '
                '`python tools/create_semantic_gt.py CONFIG` to finish it (finished shards are '
                'kept)')
        files = manifest.get('files', {})
        for name in DATA_FILES:
            path = osp.join(self.store_dir, name)
            if name not in files or not osp.isfile(path) or \
                    osp.getsize(path) != files[name]['bytes']:
                raise SemanticCacheError(f'semantic cache {self.store_dir}: {name} is missing or '
                                         'does not match the manifest; rebuild the cache')
        self.manifest = manifest
        self._arrays: Optional[Dict[str, np.ndarray]] = None

    # -- construction from a config ---------------------------------------------------------
    @staticmethod
    def store_dir_for(root: str, teacher_cfg: dict) -> str:
        """``<root>/<slug>`` for a ``semantic_teacher`` config dict."""
        return osp.join(root, describe_teacher(teacher_cfg)['slug'])

    @classmethod
    def from_config(cls, root: str, teacher_cfg: dict,
                    embed_dim: Optional[int] = None) -> 'SemanticCache':
        """Open the store of ``teacher_cfg`` under ``root`` and check it is that teacher's.

        Raises:
            SemanticCacheNotFoundError: no store for this teacher (the message lists the stores
                that are there, with their teachers).
            TeacherMismatchError: the store's identity or width differs from the config's (or from
                ``embed_dim``, e.g. the semantic head's output width).
        """
        desc = describe_teacher(teacher_cfg)
        store = osp.join(root, desc['slug'])
        if read_manifest(store) is None:
            others = []
            if osp.isdir(root):
                for name in sorted(os.listdir(root)):
                    m = read_manifest(osp.join(root, name))
                    if m is not None:
                        others.append(f'  {name}: {m.get("identity")} (embed_dim '
                                      f'{m.get("embed_dim")}, {m.get("status")})')
            msg = (f'no semantic cache for the configured teacher {desc["identity"]} '
                   f'(embed_dim {desc["embed_dim"]}) at {store}.')
            if others:
                raise TeacherMismatchError(
                    msg + ' The stores under that root belong to other teachers:\n'
                    + '\n'.join(others) + '\nBuild this teacher\'s cache with `python '
                    'tools/create_semantic_gt.py CONFIG`, or point semantic_teacher at the '
                    'teacher the cache was built with.')
            raise SemanticCacheNotFoundError(
                msg + ' Build it with `python tools/create_semantic_gt.py CONFIG` (the same '
                'config as training).')
        cache = cls(store)
        cache.check_teacher(teacher_cfg, embed_dim=embed_dim, described=desc)
        return cache

    def check_teacher(self, teacher_cfg: Optional[dict] = None,
                      embed_dim: Optional[int] = None, described: Optional[dict] = None) -> None:
        """Raise :class:`TeacherMismatchError` naming both sides unless the teacher (and
        ``embed_dim``) match this store."""
        if teacher_cfg is not None or described is not None:
            desc = described or describe_teacher(teacher_cfg)
            if desc['identity'] != self.identity or int(desc['embed_dim']) != self.embed_dim:
                raise TeacherMismatchError(
                    f'semantic cache / teacher mismatch:\n  cache  {self.store_dir}: '
                    f'{self.identity} (embed_dim {self.embed_dim})\n  config semantic_teacher: '
                    f'{desc["identity"]} (embed_dim {desc["embed_dim"]})\nRebuild the cache with '
                    '`python tools/create_semantic_gt.py CONFIG --overwrite` or configure the '
                    'teacher it was built with.')
        if embed_dim is not None and int(embed_dim) != self.embed_dim:
            raise TeacherMismatchError(
                f'semantic cache {self.store_dir} holds {self.embed_dim}-d embeddings of '
                f'{self.identity}, but {int(embed_dim)} was asked for (the semantic head\'s '
                'out_channels must be the width of semantic_teacher)')

    # -- properties -------------------------------------------------------------------------
    @property
    def identity(self) -> str:
        return self.manifest['identity']

    @property
    def embed_dim(self) -> int:
        return int(self.manifest['embed_dim'])

    @property
    def dtype(self) -> str:
        return self.manifest['dtype']

    @property
    def num_embeddings(self) -> int:
        return int(self.manifest['counts']['embeddings'])

    @property
    def num_samples(self) -> int:
        return int(self.manifest['counts']['samples'])

    @property
    def total_bytes(self) -> int:
        """Bytes of all data files (manifest and build_info excluded)."""
        return int(sum(f['bytes'] for f in self.manifest['files'].values()))

    @property
    def bytes_per_embedding(self) -> float:
        return self.total_bytes / max(self.num_embeddings, 1)

    @property
    def text_prompts(self) -> List[str]:
        return list(self.manifest.get('text', {}).get('prompts', []))

    # -- arrays -----------------------------------------------------------------------------
    @property
    def arrays(self) -> Dict[str, np.ndarray]:
        if self._arrays is None:
            self._arrays = {osp.splitext(n)[0]: np.load(osp.join(self.store_dir, n),
                                                        mmap_mode='r', allow_pickle=False)
                            for n in _ARRAYS}
        return self._arrays

    def __getstate__(self):
        state = self.__dict__.copy()
        state['_arrays'] = None  # each process maps the files itself
        return state

    @property
    def embeddings(self) -> np.ndarray:
        """(N, D) memory-mapped matrix (the store's dtype)."""
        return self.arrays['embeddings']

    def lookup(self, ann_tokens: Sequence[Optional[str]]) -> Tuple[np.ndarray, np.ndarray]:
        """Embeddings of annotation tokens.

        Args:
            ann_tokens: K tokens (None or unknown tokens allowed).

        Returns:
            (emb (K, D) float32 with zero rows where not found, found (K,) bool).
        """
        arr = self.arrays
        keys = arr['ann_sorted']
        k = len(ann_tokens)
        emb = np.zeros((k, self.embed_dim), dtype=np.float32)
        found = np.zeros(k, dtype=bool)
        if k == 0 or len(keys) == 0:
            return emb, found
        query, ok = _encode_tokens(ann_tokens, keys.dtype.itemsize)
        pos = np.searchsorted(keys, query)
        pos = np.minimum(pos, len(keys) - 1)
        found = ok & (keys[pos] == query)
        if found.any():
            rows = arr['ann_sorted_rows'][pos[found]]
            emb[found] = self.embeddings[rows]
        return emb, found

    def sample_rows(self, sample_token: str) -> Optional[range]:
        """Rows of a sample, or None if the sample is not in the store."""
        arr = self.arrays
        keys = arr['sample_sorted']
        if len(keys) == 0:
            return None
        query, ok = _encode_tokens([sample_token], keys.dtype.itemsize)
        pos = min(int(np.searchsorted(keys, query[0])), len(keys) - 1)
        if not ok[0] or keys[pos] != query[0]:
            return None
        i = int(arr['sample_sorted_idx'][pos])
        off = arr['sample_offsets']
        return range(int(off[i]), int(off[i + 1]))

    def get(self, sample_token: str) -> Dict[str, np.ndarray]:
        """``{ann_token: (D,) float32}`` of one sample (empty if it has none / is unknown)."""
        rows = self.sample_rows(sample_token)
        if rows is None or len(rows) == 0:
            return {}
        tokens = self.arrays['ann_tokens'][rows.start:rows.stop]
        emb = np.asarray(self.embeddings[rows.start:rows.stop], dtype=np.float32)
        return {t.decode('ascii'): e for t, e in zip(tokens, emb)}

    def text_embedding(self, prompt: Optional[str] = None) -> np.ndarray:
        """(D,) float32 text embedding stored with the cache (default: the background prompt)."""
        prompts = self.text_prompts
        if not prompts:
            raise SemanticCacheError(f'semantic cache {self.store_dir} has no text embeddings '
                                     '(its teacher has no text tower)')
        prompt = prompts[0] if prompt is None else prompt
        if prompt not in prompts:
            raise KeyError(f'prompt {prompt!r} is not stored; stored: {prompts}')
        return np.asarray(self.arrays['text_embeddings'][prompts.index(prompt)], np.float32)

    def excluded(self) -> List[dict]:
        """The annotations without an embedding: dicts sample, ann_token, category, reason."""
        with open(osp.join(self.store_dir, 'excluded.json'), 'r', encoding='utf-8') as f:
            return json.load(f)['annotations']

    def __repr__(self) -> str:
        return (f'{type(self).__name__}({self.store_dir!r}: {self.num_embeddings} x '
                f'{self.embed_dim} {self.dtype}, {self.identity})')
