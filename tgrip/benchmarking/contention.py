"""Training speed on an idle vs a busy CPU, per thread setting (``tools/benchmark.py
--contention CONFIG``).

Each measurement is a fresh process (OpenMP reads its environment once, when torch loads) that
builds the config's model on synthetic inputs and times ``steps`` training steps (forward,
backward of a proxy loss, AdamW step). "busy" runs it beside one single-threaded process that
spins for the whole measurement, the situation of a laptop or CI machine running one other job.
Settings and loads are interleaved round by round, so a drift of the machine's speed reaches all
of them alike.
"""
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

__all__ = ['THREAD_SETTINGS', 'bench_contention']

#: name -> (what it is, environment of the measured process). The caller's OMP_* / GOMP_* /
#: MALLOC_* / TGRIP_MALLOC_TUNING variables are not passed on, so each setting is exactly what it
#: says; the measured process imports tgrip.process_env first, as the tools do.
THREAD_SETTINGS: Dict[str, Tuple[str, Dict[str, str]]] = {
    'default': ('all cores, OpenMP default wait, glibc malloc defaults (torch alone)',
                {'TGRIP_MALLOC_TUNING': '0'}),
    'passive': ('all cores, OMP_WAIT_POLICY=PASSIVE + raised malloc thresholds (the tools\' '
                'default)', {'OMP_WAIT_POLICY': 'PASSIVE'}),
    'passive-glibc-malloc': ('all cores, OMP_WAIT_POLICY=PASSIVE, glibc malloc defaults',
                             {'OMP_WAIT_POLICY': 'PASSIVE', 'TGRIP_MALLOC_TUNING': '0'}),
    '1-thread': ('1 thread, default wait, glibc malloc defaults',
                 {'OMP_NUM_THREADS': '1', 'TGRIP_MALLOC_TUNING': '0'}),
    # libgomp's spin before sleeping, in busy-wait iterations (its default: 300000)
    'spin-10000': ('all cores, GOMP_SPINCOUNT=10000, glibc malloc defaults',
                   {'GOMP_SPINCOUNT': '10000', 'TGRIP_MALLOC_TUNING': '0'}),
    'spin-1000': ('all cores, GOMP_SPINCOUNT=1000, glibc malloc defaults',
                  {'GOMP_SPINCOUNT': '1000', 'TGRIP_MALLOC_TUNING': '0'}),
}
_PASSED_ON = ('OMP_', 'GOMP_', 'MALLOC_', 'TGRIP_MALLOC_TUNING')

_SPIN = 'import time\nend = time.time() + {seconds}\nwhile time.time() < end:\n    pass\n'


def _worker(config: str, steps: int, warmup: int, cfg_options: Optional[dict]) -> dict:
    """Run in the measured process: median seconds per training step."""
    from tgrip.process_env import MALLOC_TUNED  # as the tools: before torch allocates
    import torch
    from mmengine.registry import init_default_scope

    from tgrip.utils import load_config, register_all_modules
    from .inputs import _model_inputs
    register_all_modules(init_default_scope=False)
    cfg = load_config(config, cfg_options)
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    torch.manual_seed(0)
    model, batch, _ = _model_inputs(cfg, 1, torch.device('cpu'))
    model.train()
    optim = torch.optim.AdamW(model.parameters(), lr=1e-4)
    inputs = model.data_preprocessor(batch, True)['inputs']
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        outputs = model._forward(inputs, with_semantic=model.semantic_head is not None)
        loss = sum(v.float().square().mean() for v in outputs.values())
        optim.zero_grad()
        loss.backward()
        optim.step()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return dict(s_per_step=statistics.median(times), threads=torch.get_num_threads(),
                malloc_tuned=MALLOC_TUNED)


def _measure(config, steps, warmup, cfg_options, env, busy: bool) -> dict:
    cmd = [sys.executable, '-m', 'tgrip.benchmarking.contention', config,
           '--steps', str(steps), '--warmup', str(warmup),
           '--cfg-options', json.dumps(cfg_options or {})]
    spinner = None
    if busy:  # long enough for any measurement; killed when it ends
        spinner = subprocess.Popen([sys.executable, '-c', _SPIN.format(seconds=3600)])
    try:
        base = {k: v for k, v in os.environ.items() if not k.startswith(_PASSED_ON)}
        out = subprocess.run(cmd, env={**base, **env}, capture_output=True, text=True,
                             check=False)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    if out.returncode != 0:
        raise RuntimeError(f'contention worker failed ({" ".join(cmd)}):\n{out.stderr[-3000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_contention(config: str, steps: int = 5, warmup: int = 1, rounds: int = 2,
                     settings: Optional[Sequence[str]] = None,
                     cfg_options: Optional[dict] = None) -> List[dict]:
    """Rows ``section='contention'``: per thread setting and load, the median over ``rounds``
    of the per-step median, and busy / idle."""
    names = list(settings or THREAD_SETTINGS)
    unknown = [n for n in names if n not in THREAD_SETTINGS]
    if unknown:
        raise ValueError(f'unknown thread settings {unknown}; known: {list(THREAD_SETTINGS)}')
    results = {(n, load): [] for n in names for load in ('idle', 'busy')}
    threads, tuned = {}, {}
    for _ in range(rounds):
        for load in ('idle', 'busy'):
            for name in names:
                r = _measure(config, steps, warmup, cfg_options, THREAD_SETTINGS[name][1],
                             load == 'busy')
                results[(name, load)].append(r['s_per_step'])
                threads[(name, load)] = r['threads']
                tuned[name] = r['malloc_tuned']
    rows = []
    for name in names:
        idle = statistics.median(results[(name, 'idle')])
        busy = statistics.median(results[(name, 'busy')])
        rows.append(dict(section='contention', config=os.path.basename(config),
                         setting=THREAD_SETTINGS[name][0],
                         threads_idle=threads[(name, 'idle')],
                         threads_busy=threads[(name, 'busy')], idle_s=idle, busy_s=busy,
                         busy_over_idle=busy / idle, malloc_tuned=tuned[name], rounds=rounds,
                         steps=steps))
    return rows


def _main(argv=None) -> int:
    import argparse
    p = argparse.ArgumentParser(description='one contention measurement (internal)',
                                allow_abbrev=False)
    p.add_argument('config')
    p.add_argument('--steps', type=int, default=5)
    p.add_argument('--warmup', type=int, default=1)
    p.add_argument('--cfg-options', default='{}')
    a = p.parse_args(argv)
    print(json.dumps(_worker(a.config, a.steps, a.warmup, json.loads(a.cfg_options) or None)))
    return 0


if __name__ == '__main__':
    sys.exit(_main())
