"""OpenMP thread waiting for the tools; every tool imports this module before torch loads,
because OpenMP reads its environment once, when its library is loaded.

torch's CPU kernels run on OpenMP threads (one per core) that meet at a barrier after each
parallel region. By default a thread that reaches the barrier first spins for a while before it
sleeps; when another job keeps a core busy, the spinning threads take CPU time from the one our
barrier waits for, and each of the thousands of small regions of a training step pays for it.
``OMP_WAIT_POLICY=PASSIVE`` makes waiting threads sleep at once. Measured with
``tools/benchmark.py --contention`` (2-core Intel Xeon 2.0 GHz, numbers in the README): beside
one other busy job, a demo-size training step with 2 threads took 4.5x its idle time with the
default policy and 1.4x with PASSIVE, which costs 15 % on an idle machine. A value set in the
environment is kept.
"""
import os

os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
