"""One way for every tool to read a config: file, then ``--cfg-options``, then the late-bound
fields (:func:`resolve_config_refs`: the range, then the teacher), in that order.

mmengine merges any ``--cfg-options`` key, known or not, so a typo (``semantic_cahce.root=X``)
used to add an unused entry and the run went on with the old value. :func:`check_cfg_options`
refuses such keys first, naming the nearest valid one.
"""
import difflib
import importlib.util
import os.path as osp
import sys
from typing import Iterable, Optional

from mmengine.config import Config
from mmengine.utils import import_modules_from_strings

from .grid_refs import resolve_grid_refs
from .semantic_refs import resolve_semantic_refs

__all__ = ['load_config', 'resolve_config_refs', 'check_cfg_options', 'UnknownConfigKeyError']


class UnknownConfigKeyError(KeyError):
    """A ``--cfg-options`` key the config does not have."""

    def __str__(self) -> str:  # KeyError's repr-quoting would garble the message
        return str(self.args[0])


def _runner_arguments() -> set:
    import inspect

    from mmengine.runner import Runner
    return set(inspect.signature(Runner.__init__).parameters) - {'self'} | {'runner_type'}


def _constructor_arguments(kind) -> Optional[set]:
    """Keyword names the registered component ``kind`` accepts, or None when unknown (not
    found, ambiguous, or a constructor whose ``**kwargs`` go nowhere we can see)."""
    import inspect

    from mmengine.registry import Registry

    from tgrip import registry as registries
    found = set()
    if isinstance(kind, type):
        found.add(kind)
    else:
        for reg in vars(registries).values():
            if isinstance(reg, Registry):
                try:
                    cls = reg.get(kind)
                except Exception:  # noqa: BLE001 (a scoped name whose package is absent)
                    cls = None
                if isinstance(cls, type):
                    found.add(cls)
    if len(found) != 1:
        return None
    names = set()
    for klass in found.pop().__mro__:  # **kwargs are handed to the parent's __init__
        init = klass.__dict__.get('__init__')
        if init is None:
            continue
        try:
            params = list(inspect.signature(init).parameters.values())
        except (TypeError, ValueError):
            return None
        names |= {p.name for p in params[1:]
                  if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            return names
    return None


def _nearest(name: str, candidates: Iterable[str]) -> Optional[str]:
    close = difflib.get_close_matches(name, [str(c) for c in candidates], n=1, cutoff=0.6)
    return close[0] if close else None


def check_cfg_options(cfg: Config, options: dict) -> None:
    """Raise :class:`UnknownConfigKeyError` for a ``--cfg-options`` key that names nothing.

    Every part of a dotted key must exist, with two exceptions for the last part, which may be
    new: a key of a dict that has a ``type``, if the registered class's constructor takes it
    (any key when its signature cannot tell), and a top-level argument of mmengine's
    ``Runner`` (``work_dir``, ``load_from`` ...). List items are addressed by index
    (``train_pipeline.0.type``).
    """
    top_level = None
    for key in options:
        parts = str(key).split('.')
        node = cfg
        for depth, part in enumerate(parts):
            leaf = depth == len(parts) - 1
            where = '.'.join(parts[:depth])
            if isinstance(node, (list, tuple)):
                if part.isdigit() and int(part) < len(node):
                    node = node[int(part)]
                    continue
                raise UnknownConfigKeyError(
                    f'--cfg-options key "{key}": {where} is a list of {len(node)} items; '
                    f'"{part}" is not an index of it')
            if not hasattr(node, 'keys'):
                break  # a value (None, a number) replaced by a dict: mmengine's merge does that
            if part in node:
                node = node[part]
                continue
            if leaf and part == '_delete_':
                break
            candidates = list(node.keys())
            if leaf and depth > 0 and 'type' in node:
                accepted = _constructor_arguments(node['type'])
                if accepted is None or part in accepted:
                    break
                candidates += sorted(accepted)
            if depth == 0:
                top_level = top_level or _runner_arguments()
                if leaf and part in top_level:
                    break
            near = _nearest(part, candidates)
            scope = f'{where} has no "{part}"' if where else f'the config has no "{part}"'
            hint = (f'; did you mean "{".".join(parts[:depth] + [near])}"?' if near else
                    f'; its keys are: {", ".join(sorted(map(str, node.keys()))[:20])}')
            raise UnknownConfigKeyError(f'--cfg-options key "{key}": {scope}{hint}')


def _import_custom_modules(cfg: Config, path: str) -> None:
    """Import ``custom_imports``. A plugin package that is not installed (``projects.X`` of the
    mmdet3d convention) is looked up in the folders above the config file, so the tools need
    neither a ``sys.path`` edit nor a particular working directory."""
    custom = cfg.get('custom_imports')
    if not custom:
        return
    for name in custom.get('imports', []):
        top = name.split('.')[0]
        if importlib.util.find_spec(top) is not None:
            continue
        folder = osp.dirname(osp.abspath(path))
        while osp.dirname(folder) != folder:
            if osp.isdir(osp.join(folder, top)) or osp.isfile(osp.join(folder, f'{top}.py')):
                sys.path.insert(0, folder)
                break
            folder = osp.dirname(folder)
    import_modules_from_strings(**custom)


def resolve_config_refs(cfg: Config) -> Config:
    """Fill the late-bound fields of ``cfg`` in place: the range (:func:`resolve_grid_refs`),
    then the teacher (:func:`resolve_semantic_refs`). Every tool calls it after
    ``--cfg-options``; call it on a ``Config.fromfile`` before building from it by hand."""
    return resolve_semantic_refs(resolve_grid_refs(cfg))


def load_config(path: str, cfg_options: Optional[dict] = None) -> Config:
    """``Config.fromfile(path)``, ``cfg_options`` checked (:func:`check_cfg_options`) and merged
    in (when given), late-bound fields filled (:func:`resolve_config_refs`)."""
    cfg = Config.fromfile(path, import_custom_modules=False)
    _import_custom_modules(cfg, path)
    if cfg_options:
        check_cfg_options(cfg, cfg_options)
        cfg.merge_from_dict(cfg_options)
    return resolve_config_refs(cfg)
