"""The whole demo in one process: ``python tools/demo.py [--data-root data/demo]`` (``make demo``).

Runs the tools one after another through their ``main(argv)``, exactly as the command each step
prints (copy it to run that step alone):

    data -> infos -> semantic cache (the MiniLM text teacher) -> stage 1 (baseline) ->
    stage 2 (TGRIP, loads stage 1) -> IoU / VPQ of both and the semantic metrics of stage 2 on
    the test scene -> pictures of the stage-2 checkpoint -> text queries of its BEV map

then prints both result tables and the time of every step. One process instead of one per step
saves the start-up of each tool (importing torch, timm, mmengine and transformers). Re-runs keep the data, the infos and the cache and
train with ``--resume``: a finished stage is not trained again, an interrupted one continues.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import os

# no hub downloads: the MiniLM teacher comes from an installed package (before transformers loads)
os.environ.setdefault('HF_HUB_OFFLINE', '1')
os.environ.setdefault('TRANSFORMERS_OFFLINE', '1')
os.environ.setdefault('MPLBACKEND', 'Agg')

import argparse  # noqa: E402
import gc
import glob
import importlib.util
import os.path as osp
import shlex
import sys
import time

TOOLS_DIR = osp.dirname(osp.abspath(__file__))
CFG = 'configs/demo'
BASELINE, TGRIP = f'{CFG}/demo_baseline.py', f'{CFG}/demo_tgrip.py'
BASE_DIR, TGRIP_DIR = 'work_dirs/demo_baseline', 'work_dirs/demo_tgrip'
# 10 scenes of 16 keyframes: 8 train (80 windows), 2 held out (10 windows each): scene-0916
# validates (every choice), scene-0103 is the test scene of the table
SCENES, SAMPLES = 10, 16
STAGE1_NOTE = '(stage 1 is the baseline: no semantic head, so no sem/* metrics)'
SEM_NOTE = """\
(sem/*: the semantic head vs the MiniLM text teacher on the present frame: cos = mean
 cosine to the target on vehicle cells with one; top1 = nearest class prompt right,
 pooled / per class / mean of classes, chance = 1 / 9 prompts; iou_<class> = cells with
 cosine to the class prompt above sem/iou_threshold vs that class's cells)"""


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    p.add_argument('--data-root', default='data/demo',
                   help='where the data steps write the demo dataroot (default data/demo; the '
                        'demo configs read data/demo)')
    p.add_argument('--query-index', type=int, default=0,
                   help='test-scene window of the text queries (default 0)')
    p.add_argument('--numerics', choices=('pinned', 'native'), default='pinned',
                   help='pinned (default): CPU numerics that give the same digits on AVX2 and '
                        'AVX-512 hosts (tgrip.process_env.pin_cpu_numerics: ATen AVX2, oneDNN '
                        'AVX2, MKL COMPATIBLE, 2 threads); native: the host\'s own (faster on '
                        'some CPUs, other digits)')
    p.add_argument('--prompts', nargs='+', default=['truck', 'bus'],
                   help='text queries of the stage-2 BEV map, one picture each '
                        '(default: truck bus)')
    return p.parse_args(argv)


def load_tool(name):
    """``tools/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f'tgrip_demo_tool_{name}',
                                                  osp.join(TOOLS_DIR, f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def latest(pattern: str) -> str:
    """The newest file matching ``pattern`` (the stage-2 best checkpoint)."""
    files = sorted(glob.glob(pattern), key=osp.getmtime)
    if not files:
        raise FileNotFoundError(f'no file matches {pattern}: did stage 2 finish?')
    return files[-1]


def demo_steps(args):
    """(title, tool, argv or a callable giving it, skip reason or None) of every step; argv is
    built when the step starts, so it can name what an earlier step wrote."""
    root = args.data_root
    infos = osp.join(root, 'tgrip_infos_val.pkl')
    best = lambda: latest(f'{TGRIP_DIR}/best_bev_vpq_*.pth')  # noqa: E731
    steps = [
        ('data', 'make_demo_data', ['--out', root, '--scenes', str(SCENES), '--samples', str(SAMPLES),
                               '--workers', '2', '--skip-existing'],
         None),
        ('infos', 'create_data', ['--data-root', root, '--version', 'v1.0-mini'],
         f'{infos} exists' if osp.isfile(infos) else None),
        ('semantic cache', 'create_semantic_gt', [TGRIP, '--workers', '2', '--no-progress'],
         None),
        ('stage 1 training', 'train', [BASELINE, '--resume'], None),
        ('stage 2 training', 'train', [TGRIP, '--resume'], None),
        ('stage 1 test', 'test', [BASELINE, f'{BASE_DIR}/stage1.pth',
                                  '--table-out', f'{BASE_DIR}/results.txt'], None),
        ('stage 2 test', 'test', lambda: [TGRIP, best(), '--table-out',
                                          f'{TGRIP_DIR}/results.txt'], None),
        ('pictures', 'visualize', lambda: [TGRIP, best(), '--out-dir', f'{TGRIP_DIR}/pictures',
                                           '--num', '6', '--prompts', 'car', 'truck', 'bus'],
         None),
    ]
    for prompt in args.prompts:
        steps.append((f'query "{prompt}"', 'query_bev', lambda p=prompt: [
            TGRIP, best(), '--prompt', p, '--index', str(args.query_index),
            '--out', f'{TGRIP_DIR}/query_{p.replace(" ", "_")}.png'], None))
    return steps


def run_step(index: int, total: int, title: str, tool: str, argv) -> float:
    """Run one tool's ``main(argv)``; returns its seconds. A non-zero return code or
    SystemExit stops the demo with the step named."""
    argv = argv() if callable(argv) else argv
    print(f'\n== [{index}/{total}] {title}: python tools/{tool}.py '
          f'{" ".join(shlex.quote(a) for a in argv)}', flush=True)
    start = time.perf_counter()
    try:
        # a tool's main returns an exit code (int) or what it made (a runner, metrics, a path)
        result = load_tool(tool).main(argv)
        code = result if isinstance(result, int) and not isinstance(result, bool) else 0
        del result
    except SystemExit as exc:  # argparse errors and tools that exit: None / 0 is success
        code = exc.code or 0
    if code != 0:
        raise SystemExit(f'demo: step {title!r} (tools/{tool}.py) failed with exit code {code}')
    gc.collect()  # the runner, model and loaders of the step
    return time.perf_counter() - start


def wait_for_next_second(since: float) -> None:
    """mmengine names a run by its start second (``YYYYmmdd_HHMMSS``: log folder, logger and
    message hub instances); two runs in one process and second would share them."""
    while int(time.time()) == int(since):
        time.sleep(0.05)


def main(argv=None) -> int:
    args = parse_args(argv)
    if not osp.isfile(BASELINE):  # the demo configs name data/ and work_dirs/ relative to it
        raise SystemExit(f'demo: {BASELINE} not found: run from the repository root')
    if args.numerics == 'pinned' and tgrip.process_env.NUMERICS != 'pinned':
        tgrip.process_env.pin_cpu_numerics()  # before the first step imports torch
    print(f'numerics: {args.numerics}' + (
        f' ({tgrip.process_env.PINNED_THREADS} threads, AVX2 code paths; run a step alone with '
        f'{tgrip.process_env.NUMERICS_VAR}=pinned in front of its command for the same digits)'
        if args.numerics == 'pinned' else ' (the host\'s ISA and thread count)'))
    steps = demo_steps(args)
    timings, started = [], time.time() - 1.0
    for i, (title, tool, tool_argv, skip) in enumerate(steps, 1):
        if skip:
            print(f'\n== [{i}/{len(steps)}] {title}: skipped ({skip})')
            continue
        wait_for_next_second(started)
        started = time.time()
        timings.append((title, run_step(i, len(steps), title, tool, tool_argv)))

    print(f'\n== TGRIP demo on the test scene (in %; tiny synthetic data; {args.numerics} '
          'numerics) ==')
    with open(f'{BASE_DIR}/results.txt') as f:
        print(f.read().rstrip())
    print(STAGE1_NOTE + '\n')
    with open(f'{TGRIP_DIR}/results.txt') as f:
        print(f.read().rstrip())
    print(SEM_NOTE)
    print('\npictures (cameras | GT | prediction, teacher target | semantic maps):')
    for path in sorted(glob.glob(f'{TGRIP_DIR}/pictures/*.png') +
                       glob.glob(f'{TGRIP_DIR}/pictures/*.gif')):
        print(f'  {path}')
    print('text queries (cameras, similarity to the prompt, GT | prediction):')
    for path in sorted(glob.glob(f'{TGRIP_DIR}/query_*.png')):
        print(f'  {path}')
    print('\nseconds per step: ' + ', '.join(f'{t} {s:.0f}' for t, s in timings) +
          f'; all {sum(s for _, s in timings):.0f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
