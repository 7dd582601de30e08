"""Open-vocabulary BEV query (the paper's "where are the trucks?" figure) as a tool.

``python tools/query_bev.py CONFIG CKPT --prompt "a bus" [--index N | --scene NAME] --out F.png``

Runs the checkpoint's model with its semantic head on one window of the test split
(``--index``, default 0, or the first window of scene ``--scene``), embeds the prompt with the
text encoder of the config's ``semantic_teacher`` and writes one picture: the 6 present cameras,
the cosine similarity of every BEV cell with the prompt (predicted instances outlined), GT and
predicted instances. A one-word prompt that names a class of the teacher ("bus") is that class's
own prompt; other text is embedded as given. The checkpoint must have the semantic head (a
stage-2 training checkpoint, not an exported one).
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import os
import os.path as osp

from mmengine.config import DictAction

from tgrip.utils.config_loading import load_config


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description='Query the BEV features of a TGRIP checkpoint '
                                     'with a text prompt', allow_abbrev=False)
    parser.add_argument('config')
    parser.add_argument('checkpoint', help='a stage-2 checkpoint (with the semantic head)')
    parser.add_argument('--prompt', required=True, help='e.g. "a bus", "truck"')
    which = parser.add_mutually_exclusive_group()
    which.add_argument('--index', type=int, default=None, help='window of the test split')
    which.add_argument('--scene', default=None, help='scene name: its first window')
    parser.add_argument('--out', required=True, help='output PNG')
    parser.add_argument('--scale', type=int, default=3, help='pixels per BEV cell')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    return parser.parse_args(argv)


def pick_window(dataset, index=None, scene=None) -> int:
    """The window index of ``--index`` / ``--scene`` (default 0), checked."""
    n = len(dataset)
    if scene is not None:
        names = []
        for i in range(n):
            name = dataset.get_data_info(i).get('scene_name')
            if name == scene:
                return i
            if name not in names:
                names.append(name)
        raise KeyError(f'scene {scene!r} is not in the test split (scenes: {names})')
    index = 0 if index is None else index
    if not 0 <= index < n:
        raise IndexError(f'window index {index} out of range (the test split has {n})')
    return index


def main(argv=None):
    args = parse_args(argv)
    if not args.out.lower().endswith('.png'):
        raise ValueError(f'--out must be a .png file, got {args.out!r}')
    if not args.prompt.strip():
        raise ValueError('--prompt is empty')
    for what, path in (('config', args.config), ('checkpoint', args.checkpoint)):
        if not osp.isfile(path):
            raise FileNotFoundError(f'{what} file "{path}" does not exist')
    import cv2
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope

    from tgrip.apis import init_model
    from tgrip.registry import DATASETS
    from tgrip.utils import register_all_modules
    from tgrip.visualization import BEVInstanceVisualizer
    from tgrip.visualization.semantic_query import build_text_teacher, present_cameras, \
        prompt_texts

    register_all_modules(init_default_scope=False)
    cfg = load_config(args.config, args.cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    if cfg.model.get('semantic_head') is None:
        raise KeyError(f'{args.config}: model.semantic_head is None (a baseline config); the '
                       'query needs the semantic head of a stage-2 config and checkpoint')
    teacher_cfg = cfg.get('semantic_teacher')
    if teacher_cfg is None:
        raise KeyError(f'{args.config} has no semantic_teacher (its text encoder embeds the '
                       'prompt)')
    cfg.model.test_cfg = dict(cfg.model.get('test_cfg') or {}, semantic=True)
    model = init_model(cfg, args.checkpoint, args.device, require='semantic_head.')
    teacher = build_text_teacher(teacher_cfg.to_dict() if hasattr(teacher_cfg, 'to_dict')
                                 else dict(teacher_cfg), args.device)
    text = prompt_texts([args.prompt], teacher)[0]
    try:
        embedding = teacher.encode_texts([text])[0].float().cpu()
    except NotImplementedError as exc:
        raise TypeError(f'the teacher {type(teacher).__name__} has no text encoder') from exc

    dataset = DATASETS.build(cfg.test_dataloader.dataset)
    idx = pick_window(dataset, args.index, args.scene)
    batch = pseudo_collate([dataset[idx]])
    sample = model.test_step(batch)[0]
    vis = BEVInstanceVisualizer(name='tools_query_bev', scale=args.scale,
                                bev_grid=dict(model.bev_grid))
    picture = vis.compose_query(sample, text, sample.pred_semantic.float().cpu(), embedding,
                                present_cameras(batch['inputs']['imgs'][0], sample))
    out_dir = osp.dirname(osp.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    tmp = osp.join(out_dir, f'.{osp.basename(args.out)}.{os.getpid()}.png')
    if not cv2.imwrite(tmp, picture[..., ::-1]):
        raise OSError(f'could not write {args.out}')
    os.replace(tmp, args.out)  # no half-written picture under the final name
    print(f'{args.out}: "{text}" on window {idx} ({sample.metainfo.get("scene_name")})')
    return args.out


if __name__ == '__main__':
    main()
