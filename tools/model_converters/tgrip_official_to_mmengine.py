"""Convert an authors' released TGRIP checkpoint (PyTorch Lightning) into this framework's format.

    python tools/model_converters/tgrip_official_to_mmengine.py IN.ckpt OUT.pth [--config CFG]
    python tools/model_converters/tgrip_official_to_mmengine.py IN.ckpt OUT.pth \
        --target default --config configs/tgrip_clipl14_long.py   # to fine-tune the fixed model

The file is read weights-only (non-tensor hyper-parameter / callback objects are stood in for,
never run; any other global is refused), its keys are mapped onto the compatibility model of
``configs/official/`` and checked against the model of ``--config`` (default: by the semantic
head's width, CLIP-B/16 512-d or CLIP-L/14 768-d, long range; long and short range files have the
same keys). Every dropped key is listed with its reason in ``OUT.convert.json``; a key that cannot
be placed or a shape mismatch stops the conversion before anything is written.

``--target default`` keeps, of the converted weights, those that mean the same in the default
(fixed) architecture of ``--config`` and lists the tensors it leaves to their initialisation
(e.g. the temporal self-attention and encoder layers 2-6); use the file as that config's
``load_from``.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import sys
from collections import Counter

from tgrip.official import OfficialCheckpointError, convert_official_checkpoint


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('src', help="the authors' Lightning checkpoint (.ckpt)")
    parser.add_argument('dst', help='the converted mmengine checkpoint (.pth)')
    parser.add_argument('--config', default=None,
                        help='config whose model the weights must fit (default: by the semantic '
                        'head width; required with --target default)')
    parser.add_argument('--target', choices=('official', 'default'), default='official',
                        help='official: the compatibility model of configs/official/ (default); '
                        'default: the fixed architecture of --config, for fine-tuning')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        report = convert_official_checkpoint(args.src, args.dst, args.config, args.target)
    except (OfficialCheckpointError, FileNotFoundError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    reasons = Counter(why for _, why in report['dropped'])
    print(f'{args.src} -> {args.dst}: {report["num_tensors"]} tensors placed into the model of '
          f'{report["config"]}')
    for why, count in reasons.items():
        print(f'  dropped {count:4d}: {why}')
    if report['permuted']:
        print(f'  {len(report["permuted"])} SparseUNet weights permuted from the spconv layout')
    if report['ignored_globals']:
        print(f'  non-tensor objects stood in for (never run): {report["ignored_globals"]}')
    with open(f'{args.dst}.convert.json', 'w') as f:
        json.dump(dict(dropped=report['dropped'], permuted=report['permuted'],
                       ignored_globals=report['ignored_globals'], config=report['config'],
                       fresh_keys=report['fresh_keys']), f,
                  indent=1)
    if report['fresh_keys']:
        print(f'  {len(report["fresh_keys"])} tensors of the model are not in the file and keep '
              'their initialisation (listed in the json), e.g. '
              + ', '.join(sorted({".".join(k.split(".")[:4]) for k in report["fresh_keys"]})[:8]))
    print(f'  every dropped key: {args.dst}.convert.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
