"""Check that a config's model computes what the authors' model computes, stage by stage.

    python tools/model_converters/check_official_parity.py CONFIG --fixture FILE.npz \
        [--salt N] [--phase X] [--threads N] [--backend torch|onnxruntime|openvino]

Builds the rule checkpoint (every tensor a function of its key and shape, ``--salt`` added to the
seeds) in the authors' Lightning layout, converts it with the converter
(``tools/model_converters/tgrip_official_to_mmengine.py``) and loads it into CONFIG's model
(``tgrip.official.rule_model``), then runs it on the rule images (``--phase``) and the fixture's
camera / ego geometry. Prints per fixture tensor ``max |ours - theirs| / std(theirs)`` and, as
its last line, one flat JSON object ``{"<tensor>": value, ...}`` (null = not produced). Exit
status 1 if any value exceeds 1e-4 or is missing. The fixture must come from the same salt and
phase (its JSON summary says which); the stored ones (salt 0, phase 0):
``tgrip/official/data/official_probes_{long,short}.npz``.

``--backend onnxruntime|openvino`` exports the loaded model (full window, no semantic head,
the fixture's image size; tools/deployment/export_onnx.py) and checks the runtime's outputs
against the fixture's network outputs ``output.bev.*`` (the graph has no intermediate stages
and no semantic head, so the other tensors are not compared), same tolerance and last line.
"""
import tgrip.process_env  # noqa: F401  (first: sets OpenMP waiting before torch loads)
import argparse
import json
import sys
import tempfile
import time

import torch

from tgrip.official import (OfficialCheckpointError, fixture_inputs, load_probe_fixture,
                            probe_errors, rule_images, rule_model, run_probes)

TOLERANCE = 1e-4
# the fixture tensors an exported graph produces (network outputs without the semantic head)
RUNTIME_TENSORS = ('output.bev.', )


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0], allow_abbrev=False)
    parser.add_argument('config', help='an official config, e.g. '
                        'configs/official/tgrip_official_clipb16_long.py')
    parser.add_argument('--fixture', required=True,
                        help='official_outputs_<range>.npz; the stored ones: '
                        'tgrip/official/data/official_probes_{long,short}.npz')
    parser.add_argument('--salt', type=int, default=0, help='seed offset of the rule weights')
    parser.add_argument('--phase', type=float, default=0.0, help='phase of the rule images')
    parser.add_argument('--threads', type=int, default=None, help='torch intra-op threads')
    parser.add_argument('--backend', default='torch',
                        choices=['torch', 'onnxruntime', 'openvino'],
                        help='run the model in PyTorch or its exported graph on a runtime')
    return parser.parse_args(argv)


def runtime_outputs(args, model, fixture, inputs) -> dict:
    """The fixture's ``output.bev.*`` tensors from the exported graph of ``model`` on the
    runtime ``args.backend``."""
    from tgrip.apis import build_backend, build_export_model, export_onnx
    from tgrip.utils import load_config
    exportable = build_export_model(load_config(args.config), model)
    img_shape = tuple(int(s) for s in fixture['meta']['img'])
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        export_onnx(exportable, tmp, img_shape, split='full', inputs=inputs)
        print(f'export {time.perf_counter() - start:.1f} s', file=sys.stderr)
        backend = build_backend(args.backend, tmp, args.threads)
        start = time.perf_counter()
        outputs = backend(inputs)
        print(f'{args.backend} forward {time.perf_counter() - start:.1f} s', file=sys.stderr)
    names = dict(segmentation='binimg', offsets='offsets', centerness='centerness', flow='flow')
    return {f'output.bev.{theirs}': outputs[ours] for ours, theirs in names.items()
            if ours in outputs}


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        fixture = load_probe_fixture(args.fixture)
    except (FileNotFoundError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for key, ours in (('salt', args.salt), ('phase', args.phase)):
        if key in fixture['meta'] and float(fixture['meta'][key]) != float(ours):
            print(f'warning: the fixture was made with {key}={fixture["meta"][key]}, this run '
                  f'uses {ours}: expect no agreement', file=sys.stderr)
    try:
        model = rule_model(args.config, args.salt)
    except OfficialCheckpointError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    img_h, img_w = (int(s) for s in fixture['meta']['img'])
    num_frames, num_cams = fixture['inputs']['rots'].shape[1:3]
    images = rule_images(num_frames, num_cams, img_h, img_w, args.phase)
    if args.backend != 'torch':
        ours = runtime_outputs(args, model, fixture, fixture_inputs(fixture, images))
        fixture['probes'] = {k: v for k, v in fixture['probes'].items()
                             if k.startswith(RUNTIME_TENSORS)}
    else:
        start = time.perf_counter()
        ours = run_probes(model, fixture_inputs(fixture, images))
        print(f'forward {time.perf_counter() - start:.1f} s', file=sys.stderr)
    errors = probe_errors(ours, fixture)
    for name, err in errors.items():
        flag = 'MISSING' if err is None else ('ok' if err <= TOLERANCE else 'FAIL')
        print(f'{name:32s} {"-" if err is None else f"{err:.2e}":>10s}  {flag}')
    print(json.dumps(errors))
    return 0 if all(e is not None and e <= TOLERANCE for e in errors.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
