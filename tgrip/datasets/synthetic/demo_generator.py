"""Top level of the demo / test dataroot generator: ``generate_demo_dataroot``.

Hand-written because no library writes nuScenes-format data: it simulates scenes
(:mod:`.scenario`), renders the six cameras from the same 3D boxes (:mod:`.renderer`), derives
visibility and lidar counts from what was drawn, and writes a ``v1.0-mini`` dataroot
(:mod:`.writer`) that the unmodified nuscenes-devkit loads; one scene at a time is the work of
:class:`~.dataroot_writer.DatarootWriter`, this module checks the arguments, runs the scenes
(in worker processes if asked) and merges them in scene order. Output is generated into
``<out>.tmp-<pid>`` and renamed to ``<out>`` at the end, so an interrupted run never leaves a
half-written dataroot.
"""
import json
import multiprocessing as mp
import os
import os.path as osp
import shutil
import time
from typing import Dict, List

import numpy as np

from .dataroot_writer import ARGS_FILE, VERSION, DatarootWriter

__all__ = ['generate_demo_dataroot', 'demo_args', 'read_demo_args', 'split_scene_names',
           'MINI_TRAIN', 'MINI_VAL', 'MAX_SCENES', 'MAX_SAMPLES', 'VERSION', 'ARGS_FILE']

MINI_TRAIN = ('scene-0061', 'scene-0553', 'scene-0655', 'scene-0757', 'scene-0796',
              'scene-1077', 'scene-1094', 'scene-1100')
MINI_VAL = ('scene-0103', 'scene-0916')
MAX_SCENES = len(MINI_TRAIN) + len(MINI_VAL)
MAX_SAMPLES = 40                     # 20 s, the length of a real nuScenes scene


def split_scene_names(scenes: int) -> Dict[str, List[str]]:
    """Real mini split names for ``scenes`` scenes: max(1, scenes // 4) go to mini_val."""
    n_val = max(1, scenes // 4)
    return {'train': list(MINI_TRAIN[:scenes - n_val]), 'val': list(MINI_VAL[:n_val])}


def demo_args(scenes: int = 4, samples: int = 12, seed: int = 0,
              image_scale: float = 0.5) -> dict:
    """The record written to ``<out>/tgrip_demo_args.json`` for these arguments."""
    return {'generator': 'tgrip.datasets.synthetic', 'format': 1, 'scenes': int(scenes),
            'samples': int(samples), 'seed': int(seed), 'image_scale': float(image_scale)}


def read_demo_args(out: str):
    """The generation arguments of an existing demo dataroot, or None if there is none."""
    path = osp.join(out, ARGS_FILE)
    if not (osp.isfile(path) and osp.isfile(osp.join(out, VERSION, 'scene.json'))):
        return None
    with open(path, encoding='utf-8') as f:
        return json.load(f)


def _check_args(scenes, samples, seed, image_scale) -> None:
    def is_int(v):
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool)
    if not is_int(scenes) or not 1 <= scenes <= MAX_SCENES:
        raise ValueError(f'scenes must be an integer in [1, {MAX_SCENES}] (the v1.0-mini scene '
                         f'names), got {scenes!r}')
    if not is_int(samples) or not 2 <= samples <= MAX_SAMPLES:
        raise ValueError(f'samples must be an integer in [2, {MAX_SAMPLES}], got {samples!r}')
    if not is_int(seed) or not 0 <= seed < 2 ** 32:
        raise ValueError(f'seed must be an integer in [0, 2**32), got {seed!r}')
    if not isinstance(image_scale, (int, float)) or isinstance(image_scale, bool) or \
            not 0.1 <= float(image_scale) <= 1.0:
        raise ValueError(f'image_scale must be a number in [0.1, 1.0], got {image_scale!r}')


def _prepare_out(out: str, force: bool) -> bool:
    """Validate ``out``; returns True when an existing directory has to be replaced."""
    if osp.lexists(out) and not osp.isdir(out):
        raise FileExistsError(f'{out} exists and is not a directory')
    if osp.isdir(out) and os.listdir(out):
        if not force:
            raise FileExistsError(f'{out} exists and is not empty; pass force=True (--force) '
                                  f'to replace it')
        if not osp.isdir(osp.join(out, VERSION)):
            raise FileExistsError(f'refusing to replace {out}: it is not empty and holds no '
                                  f'{VERSION}/ folder, so it does not look like a dataroot')
        return True
    return osp.isdir(out)


def generate_demo_dataroot(out: str, scenes: int = 4, samples: int = 12, seed: int = 0,
                           image_scale: float = 0.5, force: bool = False,
                           verbose: bool = False, workers: int = 1) -> dict:
    """Write a synthetic nuScenes ``v1.0-mini`` dataroot to ``out``.

    Args:
        out: target folder; must not exist or be empty unless ``force`` (then it must be a
            previous dataroot, i.e. hold ``v1.0-mini/``).
        scenes: 1..10 scenes, named after real mini scenes (max(1, scenes // 4) in mini_val).
        samples: 2..40 keyframes per scene (2 Hz).
        seed: RNG seed; the same arguments give byte-identical files.
        image_scale: camera resolution / 1600x900 in [0.1, 1] (intrinsics scaled alike).
        force: replace an existing dataroot at ``out``.
        verbose: print one line per scene.
        workers: processes that render scenes side by side (each scene has its own random
            streams and files; the records are merged in scene order, so the files are the
            same for any number of workers).

    Returns a summary dict: 'out', 'version', 'scenes' ({'train': [...], 'val': [...]}),
    'samples', 'sample_data', 'annotations', 'annotations_by_category', 'visibility_counts',
    'images', 'lidar_sweeps', 'image_size', 'seconds', 'fully_hidden' (annotation tokens that
    project into a camera but show no pixel) and 'instances' ({instance_token: {'category',
    'scene', 'key', 'colors' (signature RGB colours, base first)}}).
    """
    _check_args(scenes, samples, seed, image_scale)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f'workers must be an int >= 1, got {workers!r}')
    image_scale = float(image_scale)
    out = osp.abspath(osp.expanduser(str(out)))
    replace = _prepare_out(out, force)
    start = time.time()
    tmp = f'{out}.tmp-{os.getpid()}'
    if osp.lexists(tmp):
        shutil.rmtree(tmp)
    os.makedirs(tmp)
    try:
        summary = _generate(tmp, scenes, samples, seed, image_scale, verbose, workers)
        if replace:
            old = f'{out}.old-{os.getpid()}'
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    summary['out'] = out
    summary['seconds'] = round(time.time() - start, 2)
    return summary


def _generate(root: str, scenes: int, samples: int, seed: int, image_scale: float,
              verbose: bool, workers: int = 1) -> dict:
    names = split_scene_names(scenes)
    w = DatarootWriter(root, samples, seed, image_scale)
    jobs = [(root, samples, seed, image_scale, si, name)
            for si, name in enumerate(names['train'] + names['val'])]
    workers = min(workers, len(jobs))
    if workers == 1:
        parts = map(_scene_part, jobs)
    else:
        # spawn: a forked child could inherit a parent's busy OpenCV / OpenMP thread pools
        # (tests generate several dataroots in one process); this module imports in ~0.2 s
        pool = mp.get_context('spawn').Pool(workers)
        parts = pool.imap(_scene_part, jobs)  # in scene order
    try:
        for (_, _, _, _, si, name), part in zip(jobs, parts):
            w.merge(part)
            if verbose:
                print(f'  {name}: {samples} samples, {part["agents"]} agents, '
                      f'{part["seconds"]:.1f} s')
    finally:
        if workers > 1:
            pool.terminate()
            pool.join()
    w.finish(demo_args(scenes, samples, seed, image_scale))
    return {
        'version': VERSION, 'scenes': names, 'samples': scenes * samples,
        'sample_data': len(w.tables.tables['sample_data']),
        'annotations': len(w.tables.tables['sample_annotation']),
        'annotations_by_category': dict(sorted(w.by_category.items())),
        'visibility_counts': dict(sorted(w.vis_counts.items())),
        'images': w.n_images, 'lidar_sweeps': w.n_sweeps, 'image_size': [w.width, w.height],
        'fully_hidden': w.fully_hidden, 'instances': w.instances,
    }


def _scene_part(job) -> dict:
    """Simulate, render and write one scene's files; returns its table records and counts
    for :meth:`DatarootWriter.merge` (runs in a worker process when ``workers > 1``)."""
    root, samples, seed, image_scale, si, name = job
    start = time.time()
    w = DatarootWriter(root, samples, seed, image_scale, make_dirs=False)
    before = {table: len(rows) for table, rows in w.tables.tables.items()}
    agents = w.scene(si, name)
    return {'rows': {table: rows[before[table]:] for table, rows in w.tables.tables.items()},
            'by_category': w.by_category, 'vis_counts': w.vis_counts,
            'instances': w.instances, 'fully_hidden': w.fully_hidden, 'maps': w.maps,
            'n_images': w.n_images, 'n_sweeps': w.n_sweeps, 'agents': agents,
            'seconds': time.time() - start}
