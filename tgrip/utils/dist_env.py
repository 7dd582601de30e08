"""Distributed runs on machines without a GPU (gloo), for tools/train.py and tools/test.py.

mmengine 0.10's ``init_dist('pytorch')`` always calls ``torch.cuda.set_device`` and its default
model wrapper passes ``device_ids=[LOCAL_RANK]``; both fail for CPU processes. When there is no
GPU, :func:`setup_cpu_distributed` initialises the gloo process group from torchrun's environment
before the Runner is built (the Runner then skips its own ``init_dist``), wraps the model in
``MMDistributedDataParallel`` without device ids, and replaces SyncBatchNorm (GPU-only) by
per-process batch norm whose running statistics ``SyncBuffersHook`` averages at every epoch end.
On GPU machines it does nothing.
"""
import gc
import os

import torch
import torch.distributed as dist

__all__ = ['init_distributed', 'setup_cpu_distributed', 'teardown_distributed']


def setup_cpu_distributed(cfg, launcher: str) -> bool:
    """Prepare ``cfg`` for a CPU (gloo) run under torchrun. Returns True if it did."""
    if launcher != 'pytorch' or torch.cuda.is_available():
        return False
    missing = [k for k in ('RANK', 'WORLD_SIZE', 'MASTER_ADDR', 'MASTER_PORT')
               if k not in os.environ]
    if missing:
        raise RuntimeError(f'--launcher pytorch needs torchrun\'s environment; missing {missing}')
    dist_cfg = dict(cfg.get('env_cfg', {}).get('dist_cfg', {}))
    dist_cfg['backend'] = 'gloo'
    cfg.setdefault('env_cfg', {})['dist_cfg'] = dist_cfg
    if not dist.is_initialized():
        kwargs = {}
        if dist_cfg.get('timeout') is not None:
            import datetime
            kwargs['timeout'] = datetime.timedelta(seconds=dist_cfg['timeout'])
        dist.init_process_group(backend='gloo', **kwargs)
    if cfg.get('model_wrapper_cfg') is None:
        cfg.model_wrapper_cfg = dict(
            type='MMDistributedDataParallel', device_ids=None, broadcast_buffers=False,
            find_unused_parameters=cfg.get('find_unused_parameters', False))
    if cfg.get('sync_bn') is not None:
        # torch's SyncBatchNorm is GPU-only: plain BN per process on CPU, and its running
        # statistics averaged over the processes at every epoch end (before the checkpoint and
        # the validation), so all ranks validate and save the same model
        cfg.sync_bn = None
    hooks = list(cfg.get('custom_hooks') or [])
    if not any(h.get('type') == 'SyncBuffersHook' for h in hooks):
        hooks.append(dict(type='SyncBuffersHook'))
    cfg.custom_hooks = hooks
    return True


def init_distributed(launcher: str) -> bool:
    """Start the process group of a script that runs without a Runner. Returns True if it did.

    GPUs: mmengine's ``init_dist`` (nccl, one GPU per local rank). CPUs under torchrun: a gloo
    group from torchrun's environment (``init_dist`` would call ``torch.cuda.set_device``).
    """
    if launcher == 'none':
        return False
    if launcher == 'pytorch' and not torch.cuda.is_available():
        dist.init_process_group(backend='gloo')
    else:
        from mmengine.dist import init_dist
        init_dist(launcher, backend='nccl' if torch.cuda.is_available() else 'gloo')
    return True


def teardown_distributed(wait: bool = True) -> None:
    """End a distributed run cleanly: wait for every rank (``wait``), then destroy the group.

    The process group must die here, not at interpreter exit: gloo's worker threads destroyed
    during interpreter finalization abort the process ("terminate called without an active
    exception", SIGABRT), which torchrun reports as a failed run although every rank finished.
    ``destroy_process_group`` only drops c10d's own reference, and the DDP wrapper's reducer holds
    another, so the caller drops its runner first and unreachable cycles are collected before
    and after the group is destroyed. After an error pass ``wait=False``: the other ranks may be
    inside another collective, and torchrun stops them anyway. No-op when no group exists.
    """
    if dist.is_available() and dist.is_initialized():
        try:
            if wait:
                dist.barrier()
        finally:
            gc.collect()  # a runner / DDP wrapper the caller let go still in a cycle
            dist.destroy_process_group()
            gc.collect()
