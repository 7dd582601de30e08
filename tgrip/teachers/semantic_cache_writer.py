"""Write side of the semantic embedding cache: atomic shards, resumable, merged by one process.

Life of a store (see :mod:`tgrip.teachers.semantic_cache` for the final layout):

1. :meth:`SemanticCacheWriter.prepare` (one process, rank 0) writes ``manifest.json`` with
   ``status: building`` and the build *key*, a hash of everything that determines the content
   (teacher identity, embed_dim, dtype, build parameters, the infos files' sha256 and sample
   counts; not their paths, so a moved or symlinked dataroot keeps its cache).
   A store that already holds another key is never mixed with this build: it is an error that
   names both (``overwrite=True`` wipes it).
2. Any process writes finished shards with :meth:`write_shard` to ``shards/<id>.npz``: written
   under a temporary name in the same folder, flushed and fsync'ed, then renamed. A shard file
   exists only complete; it carries the key, so a shard of another build is never used.
   :meth:`finished_shards` is what a rerun skips.
3. :meth:`finalise` (rank 0) merges the shards in plan order into the data files (each renamed
   into place), writes the complete manifest last, then deletes the shards.

A run killed at any point leaves either a building store (rerun: finished shards are kept, the
rest is redone, the merge gives the same bytes) or a complete one. Temporary files of a killed run
are removed by the next :meth:`prepare`.
"""
import hashlib
import json
import os
import os.path as osp
import shutil
from typing import Dict, Iterable, List, Optional, Sequence

import numpy as np

from tgrip.utils.atomic_write import atomic_write

from .semantic_cache import (DATA_FILES, FORMAT, MANIFEST, SemanticCacheError,
                             TeacherMismatchError, read_manifest)

__all__ = ['SemanticCacheWriter', 'file_sha256', 'atomic_write_bytes']

_DTYPES = {'float16': np.float16, 'float32': np.float32}
_TMP_PREFIX = '.tmp-'


def file_sha256(path: str, chunk: int = 1 << 22) -> str:
    h = hashlib.sha256()
    with open(path, 'rb') as f:
        for block in iter(lambda: f.read(chunk), b''):
            h.update(block)
    return h.hexdigest()


def _atomic(path: str, write) -> None:
    """:func:`tgrip.utils.atomic_write.atomic_write` with the cache's temporary-file prefix."""
    atomic_write(path, write, _TMP_PREFIX)


def atomic_write_bytes(path: str, data: bytes) -> None:
    _atomic(path, lambda f: f.write(data))


def _json_bytes(obj) -> bytes:
    return (json.dumps(obj, indent=1, sort_keys=True, ensure_ascii=True) + '\n').encode()


def _token_array(tokens: Sequence[str]) -> np.ndarray:
    """Fixed-width ASCII bytes (nuScenes tokens are 32 hex digits)."""
    for t in tokens:
        if not isinstance(t, str) or not t or not t.isascii():
            raise ValueError(f'tokens must be non-empty ASCII strings, got {t!r}')
    if not tokens:
        return np.zeros(0, dtype='S1')
    return np.array([t.encode('ascii') for t in tokens])


def _keyed(header: dict) -> dict:
    """The part of a store header that decides its content: the infos' paths are left out (the
    same bytes read from another folder give the same embeddings)."""
    sources = header.get('sources')
    if not isinstance(sources, dict):
        return dict(header)
    return dict(header, sources={split: {k: v for k, v in rec.items() if k != 'path'}
                                 if isinstance(rec, dict) else rec
                                 for split, rec in sources.items()})


class SemanticCacheWriter:
    """Builds one store.

    Args:
        store_dir (str): ``<semantic_cache.root>/<teacher slug>``.
        identity (str): the teacher's identity string.
        embed_dim (int): embedding width D.
        dtype (str): ``'float16'`` (default, the paper's ~1 GB) or ``'float32'``.
        build (dict): JSON-able build parameters (crop mode, min visibility, categories, shard
            size ...); part of the key.
        sources (dict): ``split -> dict(path, sha256, samples)`` of the infos files; sha256 and
            samples are part of the key, the path is recorded for information.
        teacher_cfg (dict, optional): the config dict, recorded for information.
    """

    def __init__(self, store_dir: str, identity: str, embed_dim: int, dtype: str = 'float16',
                 build: Optional[dict] = None, sources: Optional[dict] = None,
                 teacher_cfg: Optional[dict] = None):
        if dtype not in _DTYPES:
            raise ValueError(f'semantic_cache.dtype must be one of {sorted(_DTYPES)}, got '
                             f'{dtype!r}')
        self.store_dir = osp.abspath(store_dir)
        self.shard_dir = osp.join(self.store_dir, 'shards')
        self.header = dict(format=FORMAT, identity=str(identity), embed_dim=int(embed_dim),
                           dtype=dtype, build=dict(build or {}), sources=dict(sources or {}))
        self.key = hashlib.sha256(_json_bytes(_keyed(self.header))).hexdigest()[:20]
        self.teacher_cfg = teacher_cfg
        self.np_dtype = _DTYPES[dtype]

    # -- 1. prepare -------------------------------------------------------------------------
    def prepare(self, overwrite: bool = False) -> str:
        """Create / check the store; returns ``'complete'`` (nothing to do) or ``'building'``.

        Args:
            overwrite (bool): delete the store first (a complete one too) and build afresh.
        """
        existing = read_manifest(self.store_dir)
        if overwrite and osp.isdir(self.store_dir):
            if existing is None and any(not n.startswith(_TMP_PREFIX) and n != 'shards'
                                        for n in os.listdir(self.store_dir)):
                raise SemanticCacheError(f'{self.store_dir} is not a semantic cache store; not '
                                         'deleting it')
            shutil.rmtree(self.store_dir)
            existing = None
        # stores written before the key left out the infos' paths carry the key of the whole
        # header: the same build, if the paths are the same
        legacy = hashlib.sha256(_json_bytes(self.header)).hexdigest()[:20]
        if existing is not None and existing.get('key') not in (self.key, legacy):
            raise TeacherMismatchError(self._mismatch_message(existing))
        if existing is None and osp.isdir(self.store_dir):
            if any(not n.startswith(_TMP_PREFIX) for n in os.listdir(self.store_dir)):
                raise SemanticCacheError(f'{self.store_dir} exists and is not a semantic cache '
                                         'store; remove it or choose another semantic_cache.root')
        os.makedirs(self.shard_dir, exist_ok=True)
        self._remove_temporaries()
        if existing is not None and existing.get('status') == 'complete':
            self._remove_shards()
            return 'complete'
        if existing is None:
            atomic_write_bytes(osp.join(self.store_dir, MANIFEST), _json_bytes(
                dict(self.header, key=self.key, status='building', teacher=self.teacher_cfg)))
        return 'building'

    def _mismatch_message(self, existing: dict) -> str:
        diffs = []
        old, new = _keyed(existing), _keyed(self.header)
        for name in ('identity', 'embed_dim', 'dtype', 'build', 'sources', 'format'):
            if old.get(name) != new.get(name):
                diffs.append(f'  {name}:\n    store : {old.get(name)!r}\n    wanted: '
                             f'{new.get(name)!r}')
        return (f'the semantic cache at {self.store_dir} ({existing.get("status")}) was built '
                'differently:\n' + '\n'.join(diffs) + '\nUse --overwrite to rebuild it, or '
                'another semantic_cache.root.')

    def _remove_temporaries(self) -> None:
        for folder in (self.store_dir, self.shard_dir):
            if osp.isdir(folder):
                for name in os.listdir(folder):
                    if name.startswith(_TMP_PREFIX):
                        os.remove(osp.join(folder, name))

    def _remove_shards(self) -> None:
        if osp.isdir(self.shard_dir):
            shutil.rmtree(self.shard_dir)

    # -- 2. shards --------------------------------------------------------------------------
    def shard_path(self, shard_id: str) -> str:
        return osp.join(self.shard_dir, f'{shard_id}.npz')

    def _read_shard(self, shard_id: str) -> Optional[dict]:
        path = self.shard_path(shard_id)
        if not osp.isfile(path):
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception:  # unreadable: not a finished shard (cannot happen with rename)
            return None
        if str(data.get('key', '')) != self.key or str(data.get('shard_id', '')) != shard_id:
            return None
        return data

    def finished_shards(self, shard_ids: Iterable[str]) -> List[str]:
        """The given shards that are already written for this build."""
        done = []
        for sid in shard_ids:
            path = self.shard_path(sid)
            if not osp.isfile(path):
                continue
            try:
                with np.load(path, allow_pickle=False) as z:
                    ok = str(z['key']) == self.key and str(z['shard_id']) == sid
            except Exception:
                ok = False
            if ok:
                done.append(sid)
            else:
                os.remove(path)  # another build's or unreadable: redo it
        return done

    def write_shard(self, shard_id: str, samples: Sequence[str], ann_tokens: Sequence[str],
                    row_sample: Sequence[int], embeddings: np.ndarray,
                    excluded: Sequence[dict]) -> str:
        """Write one finished shard atomically.

        Args:
            shard_id (str): e.g. ``'train-00003'`` (file-name safe).
            samples: the shard's sample tokens, in order (also those without rows).
            ann_tokens: N annotation tokens, grouped by sample in ``samples`` order.
            row_sample: (N,) index into ``samples`` of each row (non-decreasing).
            embeddings: (N, D) unit vectors (cast to the store dtype).
            excluded: dicts ``sample``, ``ann_token``, ``category``, ``reason``.
        """
        emb = np.asarray(embeddings)
        n = len(ann_tokens)
        row_sample = np.asarray(row_sample, dtype=np.int64).reshape(-1)
        if emb.shape != (n, self.header['embed_dim']) or row_sample.shape != (n, ):
            raise ValueError(f'shard {shard_id}: {n} tokens, embeddings {emb.shape}, row_sample '
                             f'{row_sample.shape} (embed_dim {self.header["embed_dim"]})')
        if n and (np.any(np.diff(row_sample) < 0) or row_sample.min() < 0
                  or row_sample.max() >= len(samples)):
            raise ValueError(f'shard {shard_id}: rows must be grouped by sample in order')
        if not np.all(np.isfinite(emb)):
            raise ValueError(f'shard {shard_id}: non-finite embeddings')
        arrays = dict(
            key=np.array(self.key), shard_id=np.array(shard_id),
            samples=_token_array(list(samples)), ann_tokens=_token_array(list(ann_tokens)),
            row_sample=row_sample, embeddings=emb.astype(self.np_dtype),
            excl_sample=_token_array([e['sample'] for e in excluded]),
            excl_ann=_token_array([e['ann_token'] for e in excluded]),
            excl_category=np.array([e['category'] for e in excluded], dtype='U64'),
            excl_reason=np.array([e['reason'] for e in excluded], dtype='U32'))
        os.makedirs(self.shard_dir, exist_ok=True)
        path = self.shard_path(shard_id)
        _atomic(path, lambda f: np.savez(f, **arrays))
        return path

    # -- 3. finalise ------------------------------------------------------------------------
    def finalise(self, shard_ids: Sequence[str], text_prompts: Sequence[str] = (),
                 text_embeddings: Optional[np.ndarray] = None,
                 text_categories: Optional[Dict[str, str]] = None,
                 build_info: Optional[dict] = None) -> dict:
        """Merge the shards (in this order) into the store and mark it complete.

        Args:
            shard_ids: every shard of the plan, in plan order; all must be finished.
            text_prompts: P prompts, the background prompt first.
            text_embeddings: (P, D) their unit text embeddings (None: the teacher has none).
            text_categories: category -> prompt (recorded in the manifest).
            build_info: informative run details written to ``build_info.json``.

        Returns:
            dict: the complete manifest.
        """
        d = self.header['embed_dim']
        embs, anns, samples, offsets, excluded, shard_rows = [], [], [], [0], [], []
        for sid in shard_ids:
            data = self._read_shard(sid)
            if data is None:
                raise SemanticCacheError(f'finalise: shard {sid} of {self.store_dir} is not '
                                         'finished')
            counts = np.bincount(data['row_sample'], minlength=len(data['samples']))
            base = offsets[-1]
            offsets.extend((base + np.cumsum(counts)).tolist())
            embs.append(data['embeddings'])
            anns.extend(t.decode('ascii') for t in data['ann_tokens'])
            samples.extend(t.decode('ascii') for t in data['samples'])
            excluded.extend(dict(sample=s.decode('ascii'), ann_token=a.decode('ascii'),
                                 category=str(c), reason=str(r))
                            for s, a, c, r in zip(data['excl_sample'], data['excl_ann'],
                                                  data['excl_category'], data['excl_reason']))
            shard_rows.append(dict(id=sid, samples=int(len(data['samples'])),
                                   rows=int(len(data['ann_tokens']))))
        emb = (np.concatenate(embs) if embs else np.zeros((0, d))).astype(self.np_dtype)
        if len(set(anns)) != len(anns):
            raise SemanticCacheError('finalise: an annotation token appears twice')
        if len(set(samples)) != len(samples):
            raise SemanticCacheError('finalise: a sample token appears twice')
        ann_arr = _token_array(anns)
        sample_arr = _token_array(samples)
        ann_order = np.argsort(ann_arr, kind='stable')
        sample_order = np.argsort(sample_arr, kind='stable')
        if text_embeddings is None:
            text = np.zeros((0, d), dtype=self.np_dtype)
            text_prompts = []
        else:
            text = np.asarray(text_embeddings).astype(self.np_dtype)
            if text.shape != (len(text_prompts), d):
                raise ValueError(f'text embeddings {text.shape} for {len(text_prompts)} prompts')
        arrays = {
            'embeddings.npy': emb,
            'ann_tokens.npy': ann_arr,
            'ann_sorted.npy': ann_arr[ann_order],
            'ann_sorted_rows.npy': ann_order.astype(np.int64),
            'sample_tokens.npy': sample_arr,
            'sample_offsets.npy': np.asarray(offsets, dtype=np.int64),
            'sample_sorted.npy': sample_arr[sample_order],
            'sample_sorted_idx.npy': sample_order.astype(np.int64),
            'text_embeddings.npy': text,
        }
        for name, arr in arrays.items():
            _atomic(osp.join(self.store_dir, name),
                    lambda f, a=arr: np.save(f, np.ascontiguousarray(a), allow_pickle=False))
        reasons: Dict[str, int] = {}
        for e in excluded:
            reasons[e['reason']] = reasons.get(e['reason'], 0) + 1
        atomic_write_bytes(osp.join(self.store_dir, 'excluded.json'),
                           _json_bytes(dict(counts=reasons, annotations=excluded)))
        files = {name: dict(bytes=osp.getsize(osp.join(self.store_dir, name)),
                            sha256=file_sha256(osp.join(self.store_dir, name)))
                 for name in DATA_FILES}
        total = sum(f['bytes'] for f in files.values())
        manifest = dict(
            self.header, key=self.key, status='complete', teacher=self.teacher_cfg,
            shards=shard_rows, files=files,
            counts=dict(samples=len(samples), embeddings=int(len(anns)),
                        excluded=dict(sorted(reasons.items()))),
            bytes=dict(total=int(total),
                       per_embedding=round(total / max(len(anns), 1), 2),
                       embedding_matrix_per_row=int(d * np.dtype(self.np_dtype).itemsize)),
            text=dict(prompts=list(text_prompts), categories=dict(text_categories or {})))
        if build_info is not None:
            atomic_write_bytes(osp.join(self.store_dir, 'build_info.json'),
                               _json_bytes(build_info))
        atomic_write_bytes(osp.join(self.store_dir, MANIFEST), _json_bytes(manifest))
        self._remove_shards()
        return manifest
