"""OpenMP thread waiting for the tools; every tool imports this module before torch loads,
because OpenMP reads its environment once, when its library is loaded.

torch's CPU kernels run on OpenMP threads (one per core) that meet at a barrier after each
parallel region. By default a thread that reaches the barrier first spins for a while before it
sleeps; when another job keeps a core busy, the spinning threads take CPU time from the one our
barrier waits for, and each of the thousands of small regions of a training step pays for it.
``OMP_WAIT_POLICY=PASSIVE`` makes waiting threads sleep at once. Measured with
``tools/benchmark.py --contention`` (numbers in the README): with one other busy job on the
2 cores, a demo-size training step with 2 threads took 5.8x as long with the default policy as
with PASSIVE, and on an idle machine PASSIVE costs little. A value set in the environment is kept.
"""
import os

os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
