"""Process settings for the tools: OpenMP thread waiting, glibc's malloc thresholds and, when
asked for, pinned CPU numerics. Every tool imports this module first, before torch loads,
because OpenMP (and ATen, oneDNN, MKL, numpy, OpenCV) read their environment once, when their
library is loaded.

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

3. Pinned numerics (:func:`pin_cpu_numerics`, or ``TGRIP_NUMERICS=pinned`` in the environment):
   the same bits on AVX2 and AVX-512 hosts, for the demo's table (``tools/demo.py``).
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


# -- pinned CPU numerics (``tools/demo.py``; ``TGRIP_NUMERICS=pinned`` for any tool) -------------
#: What varies a float result between x86-64 CPUs, pinned to what every CPU with AVX2 runs alike.
#: ATen's kernels: the AVX2 build (an AVX-512 host otherwise takes other kernels); oneDNN (the
#: convolutions): at most AVX2 JIT code; MKL (BLAS): its COMPATIBLE branch, the one that Intel
#: documents as giving the same results on Intel and non-Intel CPUs (its AVX2 branch is Intel
#: only); numpy's and OpenCV's dispatched AVX-512 loops off. The thread count is pinned too:
#: reductions split by thread.
PINNED_NUMERICS_ENV = {
    'ATEN_CPU_CAPABILITY': 'avx2',
    'ONEDNN_MAX_CPU_ISA': 'AVX2',
    'MKL_CBWR': 'COMPATIBLE',
    'NPY_DISABLE_CPU_FEATURES': 'AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX '
                                'AVX512_CNL AVX512_ICL',
    'OPENCV_CPU_DISABLE': 'AVX512F,AVX512-SKX',
}
PINNED_THREADS = 2
NUMERICS_VAR = 'TGRIP_NUMERICS'  # 'pinned' or 'native' (default)
# libraries that read the variables above once, when they load
_PINNED_LIBRARIES = ('torch', 'numpy', 'cv2')


def _pin_environment(threads: int) -> dict:
    os.environ.update(PINNED_NUMERICS_ENV)
    for var in ('OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[var] = str(threads)
    os.environ[NUMERICS_VAR] = 'pinned'  # child processes and tools run alone pin themselves
    return dict(PINNED_NUMERICS_ENV, threads=threads)


def pin_cpu_numerics(threads: int = PINNED_THREADS) -> dict:
    """Pin this process's CPU numerics (:data:`PINNED_NUMERICS_ENV`, ``threads`` intra-op
    threads) so that the same computation gives the same bits on AVX2 and AVX-512 hosts. Call it
    before torch, numpy or OpenCV are imported; the values are forced (they replace what the
    environment set) and reach child processes (data workers) too. A tool started with
    ``TGRIP_NUMERICS=pinned`` is pinned when it imports this module.

    Returns:
        dict: the settings applied (the variables and ``threads``).

    Raises:
        RuntimeError: one of those libraries is already loaded (its settings are fixed).
    """
    import sys
    loaded = [name for name in _PINNED_LIBRARIES if name in sys.modules]
    if loaded:
        raise RuntimeError(f'pin_cpu_numerics: {loaded} already imported; pin before importing '
                           'them (first thing in the tool)')
    applied = _pin_environment(threads)
    import torch
    torch.set_num_threads(threads)
    return applied


NUMERICS = os.environ.get(NUMERICS_VAR, 'native')
if NUMERICS not in ('native', 'pinned'):
    raise ValueError(f'{NUMERICS_VAR}={NUMERICS!r}: expected pinned or native')
if NUMERICS == 'pinned':
    _pin_environment(PINNED_THREADS)  # torch, loaded later, takes OMP_NUM_THREADS
