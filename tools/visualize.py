"""Pictures of a checkpoint's predictions (paper Figs. 5 and 6).

``python tools/visualize.py CONFIG CKPT --out-dir DIR [--indices 0 5 9] [--prompts car truck bus]``

For every window of the test split (``test_dataloader``; ``--indices`` picks some) it writes
``DIR/<scene>_<index>_<token>.png``: the 6 present cameras, GT and predicted instances (present
ego as a black box at its position, each instance its colour, future frames fainter), and, when
the model has a semantic head, the PCA of its BEV features and the cosine similarity of every
cell with each prompt's text embedding from the config's ``semantic_teacher`` (text tower). When
the train pipeline has the semantic-GT transform, the test windows get it too and the teacher
target is drawn beside the prediction on the same PCA basis (``--no-target`` turns it off).
Then one ``DIR/<scene>.gif`` per scene over its drawn windows.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import sys

from mmengine.config import DictAction

from tgrip.utils.config_loading import load_config


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Draw predictions of a TGRIP checkpoint',
                                     allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint', help='checkpoint file (or "none": random init)')
    parser.add_argument('--out-dir', required=True)
    parser.add_argument('--indices', type=int, nargs='+', default=None,
                        help='window indices of the test split (default: the first --num)')
    parser.add_argument('--num', type=int, default=8, help='windows when --indices is not given')
    parser.add_argument('--prompts', nargs='*', default=['car', 'truck', 'bus'],
                        help='text prompts of the similarity maps (a class name -> the '
                        "teacher's prompt of that class); needs a semantic head and a "
                        'semantic_teacher in the config')
    parser.add_argument('--scale', type=int, default=3, help='pixels per BEV cell')
    parser.add_argument('--no-gif', action='store_true')
    parser.add_argument('--no-target', action='store_true',
                        help='do not load the teacher targets (semantic cache) of the windows')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    return parser.parse_args(argv)


def load_model(cfg, checkpoint: str, device: str = 'cpu'):
    from tgrip.apis import init_model
    return init_model(cfg, checkpoint, device)


def main(argv=None):
    args = parse_args(argv)
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope

    from tgrip.registry import DATASETS
    from tgrip.utils import register_all_modules
    from tgrip.utils.path_safety import path_inside, safe_filename
    from tgrip.visualization import BEVInstanceVisualizer, write_gif
    from tgrip.visualization.semantic_query import (add_semantic_targets, present_cameras,
                                                    prompt_embeddings, semantic_features)

    register_all_modules(init_default_scope=False)
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    model = load_model(cfg, args.checkpoint, args.device)
    has_head = getattr(model, 'semantic_head', None) is not None
    if has_head and not args.no_target and add_semantic_targets(cfg):
        print("visualize: drawing the teacher targets (the train pipeline's LoadSemanticTargets "
              'added to the test pipeline)')
    dataset = DATASETS.build(cfg.test_dataloader.dataset)
    indices = args.indices if args.indices is not None else range(min(args.num, len(dataset)))

    text = {}
    if has_head and args.prompts:
        teacher = cfg.get('semantic_teacher')
        teacher = teacher.to_dict() if hasattr(teacher, 'to_dict') else teacher
        text = prompt_embeddings(teacher, args.prompts, args.device)
        if not text:
            print('visualize: no text embeddings (no semantic_teacher with a text tower); '
                  'drawing the PCA map only', file=sys.stderr)

    vis = BEVInstanceVisualizer(name='tools_visualize', scale=args.scale,
                                bev_grid=dict(model.bev_grid))
    os.makedirs(args.out_dir, exist_ok=True)
    written, scenes = [], {}
    for idx in indices:
        if not 0 <= idx < len(dataset):
            raise IndexError(f'window index {idx} out of range (test split has {len(dataset)})')
        batch = pseudo_collate([dataset[idx]])
        sample = model.test_step(batch)[0]
        semantic = semantic_features(model, batch)
        meta = sample.metainfo
        scene = str(meta.get('scene_name') or meta.get('scene_token') or 'scene')
        # scene names and tokens come from the infos: plain names inside --out-dir only
        name = safe_filename(f'{scene}_{idx:05d}_{str(meta.get("token", ""))[:8]}')
        path = path_inside(args.out_dir, f'{name}.png')
        picture = vis.add_datasample(
            scene, present_cameras(batch['inputs']['imgs'][0], sample), sample, out_file=path,
            semantic=semantic[0] if semantic is not None else None, text_embeddings=text)
        scenes.setdefault(scene, []).append(picture)
        written.append(path)
        print(path)
    if not args.no_gif:
        for scene, frames in scenes.items():
            path = write_gif(frames, path_inside(args.out_dir,
                                                 f'{safe_filename(scene, "scene")}.gif'))
            written.append(path)
            print(path)
    return written


if __name__ == '__main__':
    main()
