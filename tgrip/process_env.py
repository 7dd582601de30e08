"""Process settings for the tools: OpenMP thread waiting and glibc's malloc thresholds. Every
tool imports this module first, before torch loads, because OpenMP reads its environment once,
when its library is loaded.

1. OpenMP waiting. torch's CPU kernels run on OpenMP threads (one per core) that meet at a
   barrier after each parallel region. By default a thread that reaches the barrier first spins
   for a while before it sleeps; when another job keeps a core busy, the spinning threads take
   CPU time from the one our barrier waits for, and each of the thousands of small regions of a
   training step pays for it. ``OMP_WAIT_POLICY=PASSIVE`` makes waiting threads sleep at once
   (``tools/benchmark.py --contention`` measures a training step beside a busy job with either
   policy). A value set in the environment is kept.

2. malloc thresholds (glibc only). glibc serves a block above its mmap threshold (dynamic, at
   most 32 MB by default) with a fresh ``mmap`` and returns it to the system when it is freed, so
   every large activation of every step is page-faulted in anew, and the top of the heap is
   trimmed back likewise. ``mallopt(M_MMAP_THRESHOLD, 1 GiB)`` keeps blocks below 1 GiB in the
   heap, and ``mallopt(M_TRIM_THRESHOLD, -1)`` (mallopt(3): -1 disables trimming) keeps freed
   heap memory for reuse: the paper model's backbone frees more than 1 GiB of activations side
   by side, which a finite trim threshold would hand back and fault in again at every forward.
   The cost: the process keeps its peak heap until it exits. Left alone when the environment
   sets ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` (glibc has applied those) or
   ``TGRIP_MALLOC_TUNING=0``.
"""
import ctypes
import ctypes.util
import os

os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')

# mallopt parameter numbers of glibc's malloc.h
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 1 << 30
TRIM_THRESHOLD = -1  # never trim the heap (mallopt(3))


def tune_malloc() -> bool:
    """Raise glibc's mmap threshold and turn off heap trimming for this process; True if
    applied."""
    if os.environ.get('TGRIP_MALLOC_TUNING', '1') == '0' or any(
            k in os.environ for k in ('MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_')):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        libc.gnu_get_libc_version  # noqa: B018 -- glibc only (musl, macOS: no such symbol)
    except (OSError, AttributeError):
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


MALLOC_TUNED = tune_malloc()
