"""Whether the first training iterations give the same weights under two CPU ISA settings.

    python tools/analysis_tools/numerics_check.py [--config configs/demo/demo_baseline.py]
        [--data-root data/demo] [--iters 4] [--numerics native pinned] [--rounds 1]
        [--out FILE.json]

For each numerics setting of ``tools/demo.py`` (``native``: the host's own; ``pinned``:
:func:`tgrip.process_env.pin_cpu_numerics`) and each ISA setting (``host``: as the process finds
the CPU; ``avx2``: ATen, oneDNN, MKL, numpy and OpenCV limited to AVX2, as on an AVX2-only CPU),
one fresh process generates a small demo dataroot and trains ``--iters`` iterations of the
config from seed 0 on ``--data-root``, and reports the SHA-256 of the generated files and of the
weights and the seconds of the iterations. Rounds alternate the processes. A
setting is reproducible when every ISA setting gives the same data and weights; on an AVX-512
host the native setting does not.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting; imports no torch)
import argparse
import hashlib
import json
import os
import os.path as osp
import statistics
import subprocess
import sys
import time

#: an AVX2-only CPU as the libraries see it: each one's own ISA limit
AVX2_HOST_ENV = {
    'ATEN_CPU_CAPABILITY': 'avx2',
    'ONEDNN_MAX_CPU_ISA': 'AVX2',
    'MKL_ENABLE_INSTRUCTIONS': 'AVX2',
    'NPY_DISABLE_CPU_FEATURES': 'AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX '
                                'AVX512_CNL AVX512_ICL',
    'OPENCV_CPU_DISABLE': 'AVX512F,AVX512-SKX',
}
ISA_SETTINGS = {'host': {}, 'avx2': AVX2_HOST_ENV}
NUMERICS = ('native', 'pinned')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('--config', default='configs/demo/demo_baseline.py')
    parser.add_argument('--data-root', default='data/demo')
    parser.add_argument('--iters', type=int, default=4)
    parser.add_argument('--numerics', nargs='+', choices=NUMERICS, default=list(NUMERICS))
    parser.add_argument('--isa', nargs='+', choices=sorted(ISA_SETTINGS),
                        default=['host', 'avx2'])
    parser.add_argument('--rounds', type=int, default=1)
    parser.add_argument('--out', default=None, help='write the rows as JSON')
    parser.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.iters < 1 or args.rounds < 1:
        parser.error('--iters and --rounds must be >= 1')
    if not osp.isfile(args.config):
        parser.error(f'--config {args.config}: no such file')
    return args


def weights_digest(model) -> str:
    """SHA-256 over the names and bytes of every state-dict tensor, in name order."""
    digest = hashlib.sha256()
    for name, value in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(value.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def data_digest(scenes: int = 2, samples: int = 4) -> str:
    """SHA-256 over the files of a small generated demo dataroot (names and bytes, in name
    order): the renderer and the JPEG encoder under this process's numerics."""
    import tempfile

    from tgrip.datasets.synthetic import generate_demo_dataroot
    digest = hashlib.sha256()
    with tempfile.TemporaryDirectory(prefix='tgrip_numerics_data_') as root:
        generate_demo_dataroot(root, scenes=scenes, samples=samples, seed=0, image_scale=0.25)
        for dirpath, _, files in sorted(os.walk(root)):
            for name in sorted(files):
                path = osp.join(dirpath, name)
                digest.update(osp.relpath(path, root).encode())
                with open(path, 'rb') as f:
                    digest.update(f.read())
    return digest.hexdigest()


def train_iterations(config: str, data_root: str, iters: int) -> dict:
    """Train ``iters`` iterations of ``config`` from seed 0 in this process (no validation, no
    checkpoints, constant learning rate); the weights' digests before and after."""
    import tempfile

    import torch
    from mmengine.config import Config
    from mmengine.runner import Runner

    from tgrip.utils import register_all_modules, resolve_config_refs
    register_all_modules()
    cfg = resolve_config_refs(Config.fromfile(config))
    cfg.train_dataloader.dataset.data_root = osp.join(data_root, '')
    cfg.train_dataloader.update(num_workers=0, persistent_workers=False)
    cfg.train_cfg = dict(type='IterBasedTrainLoop', max_iters=iters, val_interval=iters + 1)
    cfg.param_scheduler = []
    for key in ('val_dataloader', 'val_cfg', 'val_evaluator', 'test_dataloader', 'test_cfg',
                'test_evaluator'):
        cfg[key] = None
    cfg.default_hooks.checkpoint = None
    cfg.custom_hooks = []
    cfg.randomness = dict(seed=0)
    cfg.log_level = 'WARNING'
    with tempfile.TemporaryDirectory(prefix='tgrip_numerics_') as work_dir:
        cfg.work_dir = work_dir
        runner = Runner.from_cfg(cfg)
        before = weights_digest(runner.model)
        start = time.perf_counter()
        runner.train()
        seconds = time.perf_counter() - start
        after = weights_digest(runner.model)
    return dict(aten=torch.backends.cpu.get_cpu_capability(), threads=torch.get_num_threads(),
                init_sha256=before, sha256=after, seconds=seconds)


def run_child(args, numerics: str, isa: str) -> dict:
    env = dict(os.environ, **ISA_SETTINGS[isa])
    cmd = [sys.executable, osp.abspath(__file__), '--child', '--config', args.config,
           '--data-root', args.data_root, '--iters', str(args.iters), '--numerics', numerics]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('{')]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f'numerics_check: the {numerics} / {isa} process failed '
                           f'(exit {proc.returncode}):\n{proc.stderr[-3000:]}')
    return dict(json.loads(lines[-1]), numerics=numerics, isa=isa)


def summarise(rows: list) -> list:
    """One row per (numerics, isa): the digest (all rounds must agree) and the median seconds;
    plus ``reproducible`` per numerics (one digest over every ISA setting)."""
    out = []
    for numerics in dict.fromkeys(r['numerics'] for r in rows):
        mine = [r for r in rows if r['numerics'] == numerics]
        digests = {(r['sha256'], r['data_sha256']) for r in mine}
        for isa in dict.fromkeys(r['isa'] for r in mine):
            runs = [r for r in mine if r['isa'] == isa]
            out.append(dict(numerics=numerics, isa=isa, aten=runs[0]['aten'],
                            threads=runs[0]['threads'], sha256=runs[0]['sha256'],
                            data_sha256=runs[0]['data_sha256'],
                            stable=len({(r['sha256'], r['data_sha256']) for r in runs}) == 1,
                            trained=all(r['sha256'] != r['init_sha256'] for r in runs),
                            median_s=statistics.median(r['seconds'] for r in runs),
                            rounds_s=[round(r['seconds'], 2) for r in runs],
                            reproducible=len(digests) == 1))
    return out


def format_rows(rows: list) -> str:
    lines = ['| numerics | ISA setting | ATen | threads | data SHA-256 | weights SHA-256 | '
             'median s | same data and weights on every ISA setting |',
             '|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['numerics']} | {r['isa']} | {r['aten']} | {r['threads']} | "
                     f"{r['data_sha256'][:16]} | {r['sha256'][:16]} | {r['median_s']:.2f} | "
                     f"{'yes' if r['reproducible'] else 'no'} |")
    return '\n'.join(lines)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.child:
        if args.numerics == ['pinned']:
            tgrip.process_env.pin_cpu_numerics()
        result = train_iterations(args.config, args.data_root, args.iters)
        print(json.dumps(dict(result, data_sha256=data_digest())))
        return 0
    rows = [run_child(args, numerics, isa) for _ in range(args.rounds)
            for numerics in args.numerics for isa in args.isa]
    summary = summarise(rows)
    print(format_rows(summary))
    if args.out:
        from tgrip.benchmarking import machine
        with open(args.out, 'w') as f:
            json.dump(dict(machine=machine(), config=args.config, iters=args.iters,
                           rounds=args.rounds, rows=summary), f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
