"""Write TGRIP info files for a nuScenes dataroot.

``python tools/create_data.py --data-root data/nuscenes --version v1.0-trainval``
writes ``<data-root>/tgrip_infos_{train,val}.pkl`` (see tgrip/datasets/converters).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import time

from tgrip.datasets.converters import create_nuscenes_infos


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Create TGRIP info files from nuScenes',
                                     allow_abbrev=False)
    parser.add_argument('--data-root', required=True, help='nuScenes data root')
    parser.add_argument('--version', default='v1.0-trainval',
                        choices=['v1.0-mini', 'v1.0-trainval'])
    parser.add_argument('--out-dir', default=None, help='output dir (default: data root)')
    return parser.parse_args(argv)


def summarize(paths):
    """One line per split: scenes, samples, annotations."""
    from tgrip.utils.safe_pickle import load_info_file
    lines = []
    for split, path in paths.items():
        infos = load_info_file(path)
        data = infos['data_list']
        n_ann = sum(len(s['anns']) for s in data)
        lines.append(f'{split:>5}: {infos["metainfo"]["num_scenes"]} scenes, {len(data)} samples, '
                     f'{n_ann} annotations -> {path}')
    return '\n'.join(lines)


def main(argv=None):
    args = parse_args(argv)
    start = time.time()
    paths = create_nuscenes_infos(args.data_root, args.version, out_dir=args.out_dir)
    print(summarize(paths))
    print(f'done in {time.time() - start:.1f} s')
    return paths


if __name__ == '__main__':
    main()
