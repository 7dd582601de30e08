"""The encoding side of the teacher pass (:mod:`tgrip.teachers.cache_builder`), also timed by
``tools/benchmark.py``.

:func:`plan_shard` turns a shard of sample infos into rows (one per kept annotation, sample order
then annotation order), exclusions, and one *job* per image (all crops of one camera image of one
sample). :class:`ImageCrops` runs in DataLoader workers: it decodes an image once, cuts and squares
its crops and applies the teacher's own preprocessing. :func:`encode_shards` concatenates the
workers' crops into batches of exactly ``batch_size`` (mixing cameras and samples), so the model
is called only on full batches except at the end of a shard; a batch never spans two shards, which
makes a shard's bytes independent of which process encodes it and in what order.
"""
import os.path as osp
import sys
from typing import Dict, List

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from .crops import plan_sample, square_crop
from .prompts import BACKGROUND_PROMPT, CATEGORY_PROMPTS

__all__ = ['ImageCrops', 'plan_shard', 'encode_shards', 'text_table']


def plan_shard(shard: dict, params: dict, needs_crops: bool) -> dict:
    """Rows (sample order, then annotation order), exclusions and per-image crop jobs."""
    samples, rows, row_sample, excluded, jobs = [], [], [], [], []
    for si, info in enumerate(shard['infos']):
        samples.append(info['token'])
        cam_order = shard['cam_order'] if shard['cam_order'] and set(shard['cam_order']) == set(
            info.get('cams', {})) else None
        s_rows, s_excl = plan_sample(info, params['categories'], params['min_visibility'],
                                     needs_crops, cam_order, params['min_depth'],
                                     params['min_corner_depth'])
        excluded.extend(dict(e, sample=info['token']) for e in s_excl)
        base = len(rows)
        rows.extend(s_rows)
        row_sample.extend([si] * len(s_rows))
        if needs_crops:
            by_cam: Dict[str, List[int]] = {}
            for k, r in enumerate(s_rows):
                by_cam.setdefault(r['cam'], []).append(base + k)
            names = cam_order or list(info['cams'])
            for cam in names:  # cameras in rig order: a job = one image, all its crops
                if cam in by_cam:
                    c = info['cams'][cam]
                    jobs.append(dict(path=osp.join(shard['img_root'], c['img_path']),
                                     size=(int(c['width']), int(c['height'])),
                                     boxes=[rows[i]['box'] for i in by_cam[cam]],
                                     rows=by_cam[cam]))
    return dict(id=shard['id'], samples=samples, rows=rows, row_sample=row_sample,
                excluded=excluded, jobs=jobs)


class ImageCrops(Dataset):
    """One item per image: its crops, squared and preprocessed -> (k, 3, S, S) float tensor."""

    def __init__(self, jobs: List[dict], preprocess, crop_mode: str, fill):
        self.jobs, self.preprocess, self.crop_mode, self.fill = jobs, preprocess, crop_mode, fill

    def __len__(self):
        return len(self.jobs)

    def __getitem__(self, i):
        from PIL import Image
        job = self.jobs[i]
        try:
            with Image.open(job['path']) as im:
                img = im.convert('RGB')
        except (OSError, ValueError) as exc:
            raise OSError(f'cannot read image {job["path"]}: {exc}') from exc
        if img.size != tuple(job['size']):
            raise ValueError(f'image {job["path"]} is {img.size[0]}x{img.size[1]} but the infos '
                             f'say {job["size"][0]}x{job["size"][1]}: the boxes would not match')
        return torch.stack([self.preprocess(square_crop(img, box, self.crop_mode, self.fill))
                            for box in job['boxes']])


# ----------------------------------------------------------------------------- encoding
def encode_shards(teacher, plans: List[dict], batch_size: int, workers: int, crop_mode: str,
                  progress: bool):
    """Yield (plan, (N, D) float32 embeddings) shard by shard, in order."""
    needs_crops = teacher.needs_crops
    total = sum(len(p['rows']) for p in plans)
    bar = None
    if progress and total:
        from tqdm import tqdm  # crops/s and ETA
        bar = tqdm(total=total, unit='crop', desc='encoding', smoothing=0.05, mininterval=1.0,
                   dynamic_ncols=True)
    it = None
    if needs_crops:
        jobs = [j for p in plans for j in p['jobs']]
        loader = DataLoader(ImageCrops(jobs, teacher.preprocess, crop_mode, teacher.pad_fill),
                            batch_size=None, shuffle=False, num_workers=workers,
                            pin_memory=teacher.device.type != 'cpu',
                            prefetch_factor=4 if workers else None)
        it = iter(loader)
    for plan in plans:
        rows = plan['rows']
        emb = np.zeros((len(rows), teacher.embed_dim), dtype=np.float32)
        cats = [r['category'] for r in rows]

        def run(pixels, idx):
            out = teacher.encode_annotations(pixels, [cats[i] for i in idx])
            emb[idx] = out.float().cpu().numpy()
            if bar is not None:
                bar.update(len(idx))

        if needs_crops:
            buf, buf_rows = [], []
            for job in plan['jobs']:
                buf.append(next(it))
                buf_rows.extend(job['rows'])
                while len(buf_rows) >= batch_size:
                    pixels = torch.cat(buf) if len(buf) > 1 else buf[0]
                    run(pixels[:batch_size], buf_rows[:batch_size])
                    buf, buf_rows = [pixels[batch_size:]], buf_rows[batch_size:]
            if buf_rows:  # a batch never spans two shards: shard content is order-independent
                run(torch.cat(buf), buf_rows)
        else:
            for start in range(0, len(rows), batch_size):
                run(None, list(range(start, min(start + batch_size, len(rows)))))
        yield plan, emb
    if bar is not None:
        bar.close()


def text_table(teacher, categories):
    """(prompts, (P, D) embeddings or None, category -> prompt) for the cache's text rows."""
    mapping = dict(getattr(teacher, 'prompts', None) or CATEGORY_PROMPTS)
    cat_prompts = {c: mapping[c] for c in categories if c in mapping}
    prompts = [BACKGROUND_PROMPT]
    for p in cat_prompts.values():
        if p not in prompts:
            prompts.append(p)
    try:
        emb = teacher.encode_texts(prompts).float().cpu().numpy()
    except NotImplementedError:
        return [], None, {}
    except RuntimeError as exc:
        print(f'warning: no text embeddings stored ({exc}); background="text" will not be '
              'available with this cache', file=sys.stderr)
        return [], None, {}
    return prompts, emb, cat_prompts
