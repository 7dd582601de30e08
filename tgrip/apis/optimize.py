"""One inference-optimisation step for a built model whose weights are loaded.

:func:`optimize_for_inference` rewrites a model for inference, outside the model: the model
is built and its checkpoint loaded as usual (the state dict is the plain model's), then

- ``fold_bn``: every batch norm that directly follows a convolution is folded into the
  convolution's weight and bias and replaced by ``nn.Identity``
  (:func:`tgrip.models.layers.fold_batch_norms`);
- ``winograd``: every plain 3x3 / stride-1 convolution is replaced by a
  :class:`~tgrip.models.layers.WinogradConv2d` on the same weights (NNPACK's Winograd
  kernels for CPU float32; needs NNPACK);
- ``fast_gelu``: every tanh GELU is replaced by a :class:`~tgrip.models.layers.FastGELUTanh`
  (the same function in fewer passes).

They run in this order, so a folded convolution can then take the Winograd kernels. Each
changes the outputs by float rounding only (tests in tests/test_models/test_layers/). ``init_model(...,
optimize=...)`` applies the step; the tools take it as ``--optimize fold_bn,winograd,fast_gelu``
(``tools/test.py``, ``tools/stream.py``; ``tools/benchmark.py --fast-cpu`` times it). The
exported ONNX graphs are never optimised here: the runtimes fold and pick kernels themselves.
"""
from typing import Dict, List, Optional, Union

from mmengine.logging import print_log
from mmengine.model import is_model_wrapper
from torch import nn

from tgrip.models.layers import fold_batch_norms, use_fast_gelu, use_winograd_convs
from tgrip.utils.names import did_you_mean

__all__ = ['optimize_for_inference', 'optimize_options', 'tool_optimize_options',
           'OPTIMIZATIONS', 'OPTIMIZE_DEFAULTS', 'OPTIMIZE_REPORT_ATTR', 'OPTIMIZE_HELP']

# the rewrites, in the order they are applied
OPTIMIZATIONS = ('fold_bn', 'winograd', 'fast_gelu')
# fold_bn removes a pass over each folded activation on any device; winograd and fast_gelu
# are CPU kernels (NNPACK, a sliced sigmoid loop) whose gain depends on the CPU: asked for
OPTIMIZE_DEFAULTS = dict(fold_bn=True, winograd=False, fast_gelu=False)
# attribute of an optimised model: {rewrite: [names of the rewritten modules]}
OPTIMIZE_REPORT_ATTR = 'inference_optimizations'

# the tools' --optimize option (tools/test.py, tools/stream.py)
OPTIMIZE_HELP = ('inference rewrites of the loaded PyTorch model, comma-separated: fold_bn '
                 '(batch norms folded into their convolutions), winograd (NNPACK 3x3 '
                 'convolutions), fast_gelu (the tanh GELU in sigmoid form), or all; outputs '
                 'change by float rounding only (docs/inference.md)')

Spec = Union[None, bool, str, List[str], tuple, Dict[str, bool]]


def _check_names(names, what: str) -> None:
    for name in names:
        if name not in OPTIMIZATIONS:
            raise ValueError(f'{what}: unknown inference optimisation {name!r}'
                             f'{did_you_mean(name, OPTIMIZATIONS)}'
                             f' (known: {", ".join(OPTIMIZATIONS)}, or "all")')


def optimize_options(spec: Spec, what: str = 'optimize') -> Optional[Dict[str, bool]]:
    """The keyword arguments of :func:`optimize_for_inference` that ``spec`` asks for, or
    None for no optimisation step.

    Args:
        spec: None, False, ``''`` or ``'none'``: no step. True: the defaults
            (:data:`OPTIMIZE_DEFAULTS`). A comma-separated string or a list of names (a CLI's
            ``--optimize fold_bn,winograd``): exactly those (``'all'``: every one). A dict (a
            config's): keyword arguments, the defaults for the keys it leaves out.
        what (str): the name errors give the setting.

    Raises:
        ValueError: an unknown name or a value that is not True / False.
    """
    if spec is None or spec is False:
        return None
    if spec is True:
        return dict(OPTIMIZE_DEFAULTS)
    if isinstance(spec, dict):
        _check_names(spec, what)
        for name, value in spec.items():
            if not isinstance(value, bool):
                raise ValueError(f'{what}: {name} must be True or False, got {value!r}')
        return dict(OPTIMIZE_DEFAULTS, **spec)
    if isinstance(spec, str):
        if spec.strip().lower() in ('', 'none'):
            return None
        spec = [s.strip() for s in spec.split(',') if s.strip()]
    names = list(spec)
    if [n.lower() for n in names] == ['all']:
        names = list(OPTIMIZATIONS)
    _check_names(names, what)
    return {name: name in names for name in OPTIMIZATIONS}


def tool_optimize_options(value: Optional[str], backend: str = 'torch'
                          ) -> Optional[Dict[str, bool]]:
    """A tool's ``--optimize NAMES`` (:data:`OPTIMIZE_HELP`) as :func:`optimize_options`
    reads it, refused beside a runtime ``--backend`` (whose network is the exported graph).

    Raises:
        ValueError: for the tool's parser error.
    """
    options = optimize_options(value, '--optimize')
    if options is not None and backend != 'torch':
        raise ValueError(f'--optimize rewrites the PyTorch network; with --backend {backend} '
                         'the network is the exported graph, whose runtime folds batch norms '
                         'itself')
    return options


def optimize_for_inference(model: nn.Module, fold_bn: bool = True, winograd: bool = False,
                           fast_gelu: bool = False) -> nn.Module:
    """Rewrite a loaded model for inference, in place (see the module docstring).

    The model is put in eval mode and its parameters stop requiring gradients: the result is
    an inference model (the Winograd and fast-GELU modules refuse training mode; a folded
    model has lost its batch norms). Load checkpoints before this step: the folded model's
    state dict has other keys. Applying the step again rewrites only what is left.

    Args:
        model (nn.Module): a built model with its weights (a model wrapper: its module).
        fold_bn (bool): fold batch norms into their convolutions. Default True.
        winograd (bool): NNPACK Winograd 3x3 convolutions (CPU float32). Default False.
        fast_gelu (bool): the sigmoid-form tanh GELU. Default False.

    Returns:
        nn.Module: ``model``; ``model.inference_optimizations`` (:data:`OPTIMIZE_REPORT_ATTR`)
        lists per rewrite the names of the modules it rewrote (over every call).

    Raises:
        RuntimeError: ``winograd=True`` where NNPACK does not run.
    """
    for name, value in (('fold_bn', fold_bn), ('winograd', winograd),
                        ('fast_gelu', fast_gelu)):
        if not isinstance(value, bool):
            raise ValueError(f'optimize_for_inference: {name} must be True or False, got '
                             f'{value!r}')
    inner = model.module if is_model_wrapper(model) else model
    inner.eval()
    inner.requires_grad_(False)
    steps = dict(fold_bn=(fold_bn, fold_batch_norms), winograd=(winograd, use_winograd_convs),
                 fast_gelu=(fast_gelu, use_fast_gelu))
    report = {name: list(done) for name, done in
              (getattr(inner, OPTIMIZE_REPORT_ATTR, None) or {}).items()}
    counts = {}
    for name in OPTIMIZATIONS:
        wanted, rewrite = steps[name]
        if wanted:
            names = rewrite(inner)
            report.setdefault(name, []).extend(names)
            counts[name] = len(names)
    setattr(inner, OPTIMIZE_REPORT_ATTR, report)
    if counts:
        print_log('optimize_for_inference: ' + ', '.join(
            f'{name} {count} module(s)' for name, count in counts.items()), logger='current')
    return model
