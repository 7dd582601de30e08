"""Write a synthetic nuScenes-format ``v1.0-mini`` dataroot for demos and tests.

Example::

    python tools/make_demo_data.py --out data/demo --scenes 4 --samples 12 --seed 0

The result loads with the unmodified devkit: ``NuScenes('v1.0-mini', dataroot='data/demo')``.
Works from any working directory.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import sys

from tgrip.datasets.synthetic import (demo_args, generate_demo_dataroot,
                                      read_demo_args)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    p.add_argument('--out', default='data/demo', help='dataroot to create (default data/demo)')
    p.add_argument('--scenes', type=int, default=4,
                   help='number of scenes, 1-10; max(1, S // 4) go to mini_val (default 4)')
    p.add_argument('--samples', type=int, default=12,
                   help='keyframes per scene at 2 Hz, 2-40 (default 12)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--image-scale', type=float, default=0.5,
                   help='image size / 1600x900, 0.1-1.0 (default 0.5 -> 800x450)')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--force', action='store_true',
                      help='replace an existing dataroot at --out')
    mode.add_argument('--skip-existing', action='store_true',
                      help='do nothing if --out already holds a demo dataroot made with the '
                           'same arguments (an error if it was made with other ones)')
    p.add_argument('--workers', type=int, default=min(4, os.cpu_count() or 1),
                   help='processes that render scenes side by side; the files do not depend '
                        'on it (default: min(4, CPUs))')
    p.add_argument('--quiet', action='store_true', help='print nothing but errors')
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.skip_existing:
        have = read_demo_args(args.out)
        if have is not None:
            want = demo_args(args.scenes, args.samples, args.seed, args.image_scale)
            if have == want:
                if not args.quiet:
                    print(f'{args.out} already holds this demo dataroot; skipped')
                return 0
            print(f'make_demo_data.py: error: {args.out} holds a demo dataroot made with other '
                  f'arguments ({have}); pass --force to replace it', file=sys.stderr)
            return 2
    try:
        s = generate_demo_dataroot(args.out, scenes=args.scenes, samples=args.samples,
                                   seed=args.seed, image_scale=args.image_scale,
                                   force=args.force, verbose=not args.quiet,
                                   workers=args.workers)
    except (ValueError, FileExistsError) as e:
        print(f'make_demo_data.py: error: {e}', file=sys.stderr)
        return 2
    if not args.quiet:
        print(f'Wrote {s["out"]} ({s["version"]}) in {s["seconds"]:.1f} s')
        print(f'  scenes: train {", ".join(s["scenes"]["train"]) or "-"}; '
              f'val {", ".join(s["scenes"]["val"])}')
        print(f'  samples: {s["samples"]}, images: {s["images"]} '
              f'({s["image_size"][0]}x{s["image_size"][1]}), lidar sweeps: {s["lidar_sweeps"]}')
        print(f'  annotations: {s["annotations"]} (visibility '
              + ', '.join(f'{k}: {v}' for k, v in s['visibility_counts'].items()) + ')')
        for cat, n in s['annotations_by_category'].items():
            print(f'    {cat:30s} {n}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
