"""DataLoader worker seeding that differs per epoch and survives ``--resume``.

mmengine's default ``worker_init_fn`` seeds numpy / random / torch in every worker with
``seed + worker_id + rank * num_workers``: the same numbers every time workers start. With
non-persistent workers every epoch then replays epoch 0's augmentation; with persistent workers
a resumed run restarts the streams from epoch 0's seeds and no longer equals the uninterrupted
run. torch itself already gives each worker ``torch.initial_seed() = base_seed + worker_id``,
where ``base_seed`` is drawn from the main process' generator each time an epoch's iterator is
made. That generator is seeded by ``randomness.seed`` (per rank with ``diff_rank_seed``) and
checkpointed by :class:`RandomStateHook`, so seeding numpy and ``random`` from it gives streams
that are reproducible, distinct per epoch, rank and worker, and equal after a resume (with
``persistent_workers=False``). Hand-written: this is the seeding recipe of the PyTorch
"randomness in multi-process data loading" notes, wrapped for mmengine's ``worker_init_fn``.
"""
import random

import numpy as np
import torch

from tgrip.registry import FUNCTIONS

__all__ = ['seed_worker_from_torch']


@FUNCTIONS.register_module()
def seed_worker_from_torch(worker_id: int) -> None:
    """``worker_init_fn``: numpy and ``random`` take the worker's torch seed.

    Config: ``train_dataloader = dict(..., persistent_workers=False,
    worker_init_fn=dict(type='tgrip.seed_worker_from_torch'))``.
    """
    seed = torch.initial_seed()  # base_seed (from the main process) + worker_id
    np.random.seed(seed % 2**32)
    random.seed(seed)
