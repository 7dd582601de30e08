"""The checkpoint ``--resume auto`` continues from: the newest one that can be read and holds
finite weights, said when it is not the one mmengine's ``last_checkpoint`` names."""
import glob
import os.path as osp
import re
from typing import Callable, Optional

from .errors import CheckpointError, CheckpointReadError
from .finite import non_finite_tensors
from .safe_load import checkpoint_problem, safe_torch_load

__all__ = ['find_resumable_checkpoint']

_STEP_RE = re.compile(r'(?:epoch|iter)_(\d+)\.pth$')


def _resume_problem(path: str) -> Optional[str]:
    """Why ``path`` cannot be resumed from: unreadable, or NaN / inf weights (a file of a run
    that diverged before non-finite checkpoints were refused), else None."""
    problem = checkpoint_problem(path)
    if problem is not None:
        return problem
    try:
        ckpt = safe_torch_load(path, map_location='cpu')
    except CheckpointError as exc:
        return str(exc)
    bad = non_finite_tensors(ckpt.get('state_dict') if isinstance(ckpt, dict) else None)
    return f'{len(bad)} weights hold NaN / inf (e.g. {bad[:3]})' if bad else None


def find_resumable_checkpoint(work_dir: str, log: Callable[[str], None] = print) -> Optional[str]:
    """The checkpoint ``--resume auto`` continues from, or None when there is none at all.

    mmengine's ``last_checkpoint`` pointer first; when it is missing or names a broken file or
    one with non-finite weights, the newest good ``epoch_*.pth`` / ``iter_*.pth`` (said through
    ``log``).

    Raises:
        CheckpointReadError: the folder has checkpoints but none is usable (each named with
            its problem), instead of silently starting a new run.
    """
    if not osp.isdir(work_dir):
        return None
    from mmengine.runner import find_latest_checkpoint
    pointer = osp.join(work_dir, 'last_checkpoint')
    latest = find_latest_checkpoint(work_dir) if osp.isfile(pointer) else None
    broken = []
    if latest:
        problem = _resume_problem(latest)
        if problem is None:
            return latest
        broken.append((latest, problem))
    found = [p for p in glob.glob(osp.join(work_dir, '*.pth')) if _STEP_RE.search(p)]
    found.sort(key=lambda p: (int(_STEP_RE.search(p).group(1)), osp.getmtime(p)), reverse=True)
    for path in found:
        if latest and osp.abspath(path) == osp.abspath(latest):
            continue
        problem = _resume_problem(path)
        if problem is None:
            if broken:
                log(f'--resume: {broken[0][0]} (named by last_checkpoint) cannot be used: '
                    f'{broken[0][1]}; resuming from {path} instead')
            elif latest is None:
                log(f'--resume: no last_checkpoint in {work_dir}; resuming from {path}, the '
                    'newest readable checkpoint')
            return path
        broken.append((path, problem))
    if broken:
        listing = '\n'.join(f'  {p}: {why}' for p, why in broken)
        raise CheckpointReadError(
            f'--resume: {work_dir} has checkpoints but none can be read or resumed from:\n{listing}\nRemove '
            'them to start a new run, or pass --resume PATH of a good checkpoint.')
    return None
