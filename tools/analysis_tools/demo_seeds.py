"""Stage 2 (semantic head) against stage 1 (baseline) of the demo over several seeds.

    python tools/analysis_tools/demo_seeds.py [--seeds 0 1 2] [--work-dir work_dirs/demo_seeds]
        [--numerics pinned] [--out FILE.json]

For each seed, as ``make demo`` does after its data steps (``data/demo`` and its semantic cache
must exist: run ``make demo`` first): stage 1 trains ``configs/demo/demo_baseline.py``, stage 2
trains ``configs/demo/demo_tgrip.py`` from that seed's stage 1, the control trains
``configs/demo/demo_tgrip_no_head.py`` from it too (stage 2 without the semantic head: the same
iterations, data and frozen modules), and ``tools/test.py`` scores all three on the test scene.
The seed is ``randomness.seed`` (initialisation, augmentation, data order). Prints IoU and VPQ
per seed, with mean and sample standard deviation, stage 2 against stage 1 and against the
control, and the semantic top-1 of stage 2 per class, in %; ``--out`` stores them as fractions,
and ``--from-json`` prints a stored file again (one without the control, too). Seed 0 repeats
``make demo``'s own run.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting; imports no torch)
import argparse
import glob
import importlib.util
import json
import os.path as osp
import statistics
import sys

TOOLS_DIR = osp.dirname(osp.dirname(osp.abspath(__file__)))
BASELINE, TGRIP = 'configs/demo/demo_baseline.py', 'configs/demo/demo_tgrip.py'
CONTROL = 'configs/demo/demo_tgrip_no_head.py'
BEV_KEYS = ('bev/iou', 'bev/vpq')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--work-dir', default='work_dirs/demo_seeds')
    parser.add_argument('--numerics', choices=('pinned', 'native'), default='pinned',
                        help='as tools/demo.py (default pinned)')
    parser.add_argument('--out', default=None, help='write the results as JSON')
    parser.add_argument('--from-json', default=None,
                        help='print the tables of a stored --out file instead of training')
    args = parser.parse_args(argv)
    if len(set(args.seeds)) != len(args.seeds):
        parser.error(f'--seeds {args.seeds}: each seed once')
    return args


def load_tool(name):
    spec = importlib.util.spec_from_file_location(f'tgrip_seeds_tool_{name}',
                                                  osp.join(TOOLS_DIR, f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_seed(seed: int, work_dir: str) -> dict:
    """Train and test stage 1, stage 2 and the control of one seed; their metric dicts."""
    import gc
    train, test = load_tool('train'), load_tool('test')
    base_dir = osp.join(work_dir, 'baseline')
    seed_opt = f'randomness.seed={seed}'
    train.main([BASELINE, '--work-dir', base_dir, '--resume', '--cfg-options', seed_opt])
    gc.collect()
    stage1 = osp.join(base_dir, 'stage1.pth')
    results = dict(stage1=test.main([BASELINE, stage1]))
    for stage, config, name in (('stage2', TGRIP, 'tgrip'), ('control', CONTROL, 'no_head')):
        stage_dir = osp.join(work_dir, name)
        train.main([config, '--work-dir', stage_dir, '--resume', '--cfg-options', seed_opt,
                    f'load_from={stage1}'])
        gc.collect()
        best = sorted(glob.glob(osp.join(stage_dir, 'best_bev_vpq_*.pth')), key=osp.getmtime)
        if not best:
            raise FileNotFoundError(f'seed {seed}: no best_bev_vpq_*.pth in {stage_dir}')
        results[stage] = test.main([config, best[-1]])
        gc.collect()
    return {stage: {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
            for stage, metrics in results.items()}


def spread(values) -> dict:
    values = list(values)
    return dict(mean=statistics.mean(values),
                std=statistics.stdev(values) if len(values) > 1 else 0.0)


def summarise(per_seed: dict) -> dict:
    """Mean and sample std of IoU / VPQ per stage, of stage 2 - stage 1 and stage 2 - control
    (when the runs have the control), and of the semantic top-1 metrics of stage 2."""
    out = {}
    runs = list(per_seed.values())
    stages = ['stage1', 'stage2'] + (['control'] if all('control' in r for r in runs) else [])
    for stage in stages:
        for key in BEV_KEYS:
            out[f'{stage} {key}'] = spread(r[stage][key] for r in runs)
    for other in stages[:1] + stages[2:]:
        for key in BEV_KEYS:
            out[f'stage2 - {other} {key}'] = spread(r['stage2'][key] - r[other][key]
                                                    for r in runs)
    top1 = sorted(k for k in runs[0]['stage2'] if k.startswith('sem/top1'))
    for key in top1:
        out[f'stage2 {key}'] = spread(r['stage2'][key] for r in runs)
    return out


def format_tables(per_seed: dict, summary: dict) -> str:
    """The per-seed and summary tables in % (the metrics are fractions)."""
    control = all('control' in r for r in per_seed.values())
    head = '| seed | stage 1 IoU | stage 1 VPQ | stage 2 IoU | stage 2 VPQ | stage 2 top-1 |'
    lines = [head + (' control IoU | control VPQ |' if control else ''),
             '|---' * (8 if control else 6) + '|']
    for seed, r in per_seed.items():
        values = [r['stage1']['bev/iou'], r['stage1']['bev/vpq'], r['stage2']['bev/iou'],
                  r['stage2']['bev/vpq'], r['stage2'].get('sem/top1', float('nan'))]
        if control:
            values += [r['control']['bev/iou'], r['control']['bev/vpq']]
        lines.append(f'| {seed} | ' + ' | '.join(f'{100 * v:.2f}' for v in values) + ' |')
    lines += ['', '| metric (%) | mean | std |', '|---|---|---|']
    lines += [f"| {k} | {100 * v['mean']:.2f} | {100 * v['std']:.2f} |"
              for k, v in summary.items()]
    return '\n'.join(lines)


def main(argv=None):
    args = parse_args(argv)
    if args.from_json:
        with open(args.from_json) as f:
            stored = json.load(f)
        print(format_tables(stored['per_seed'], stored['summary']))
        return stored['summary']
    if not osp.isfile(BASELINE):
        raise SystemExit(f'demo_seeds: {BASELINE} not found: run from the repository root')
    if args.numerics == 'pinned' and tgrip.process_env.NUMERICS != 'pinned':
        tgrip.process_env.pin_cpu_numerics()
    per_seed = {seed: run_seed(seed, osp.join(args.work_dir, f'seed{seed}'))
                for seed in args.seeds}
    summary = summarise(per_seed)
    print(f'\n== demo, {len(per_seed)} seeds, test scene, {args.numerics} numerics (in %) ==')
    print(format_tables(per_seed, summary))
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(dict(seeds=args.seeds, numerics=args.numerics, per_seed=per_seed,
                           summary=summary), f, indent=1)
    return summary


if __name__ == '__main__':
    sys.exit(0 if main() is not None else 1)
