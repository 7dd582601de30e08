"""One way for every tool to read a config: file, then ``--cfg-options``, then the late-bound
fields (:func:`resolve_config_refs`: the range, then the teacher), in that order.

mmengine merges any ``--cfg-options`` key, known or not, so a typo (``semantic_cahce.root=X``)
used to add an unused entry and the run went on with the old value. :func:`check_cfg_options`
refuses such keys first, naming the nearest valid one.
"""
import importlib.util
import os.path as osp
import sys
from typing import Optional

from mmengine.config import Config
from mmengine.utils import import_modules_from_strings

from .grid_refs import resolve_grid_refs
from .names import nearest_name
from .semantic_refs import resolve_semantic_refs

__all__ = ['load_config', 'resolve_config_refs', 'check_cfg_options', 'config_from_text',
           'UnknownConfigKeyError', 'LateBoundKeyError', 'UnsafeConfigError']


class UnknownConfigKeyError(KeyError):
    """A ``--cfg-options`` key the config does not have."""

    def __str__(self) -> str:  # KeyError's repr-quoting would garble the message
        return str(self.args[0])


class UnsafeConfigError(ValueError):
    """Config text stored in a file (a checkpoint's ``meta.cfg``) that is not plain data."""


def _literal(node, source: str):
    """The value of a literal expression: constants, lists, tuples, sets, dicts, ``dict(k=v)``
    and signed numbers. Anything else (a name, attribute, other call, lambda ...) is refused."""
    import ast
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple, ast.Set)):
        items = [_literal(e, source) for e in node.elts]
        return {ast.List: list, ast.Tuple: tuple, ast.Set: set}[type(node)](items)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {_literal(k, source): _literal(v, source) for k, v in zip(node.keys, node.values)}
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == 'dict'
            and not node.args and all(k.arg is not None for k in node.keywords)):
        return {k.arg: _literal(k.value, source) for k in node.keywords}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) and \
            isinstance(node.operand, ast.Constant) and isinstance(node.operand.value,
                                                                  (int, float)):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    raise UnsafeConfigError(f'{source}: line {getattr(node, "lineno", "?")}: '
                            f'{ast.unparse(node)[:80]!r} is not plain data; a stored config may '
                            'hold only literals and dict(...) (it is parsed, never run)')


def config_from_text(text: str, source: str = 'config text') -> Config:
    """A :class:`Config` from ``key = literal`` text (mmengine's ``pretty_text``), parsed
    without running it: the way to read a config stored inside a file a user passes.

    Raises:
        UnsafeConfigError: a statement or expression that is not a plain assignment of data.
    """
    import ast
    try:
        tree = ast.parse(text, filename=source)
    except SyntaxError as exc:
        raise UnsafeConfigError(f'{source}: not a config ({exc})') from None
    out = {}
    for stmt in tree.body:
        if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                and isinstance(stmt.targets[0], ast.Name)):
            raise UnsafeConfigError(f'{source}: line {stmt.lineno}: only `name = value` '
                                    'assignments are allowed in a stored config')
        out[stmt.targets[0].id] = _literal(stmt.value, source)
    return Config(out)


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


class LateBoundKeyError(UnknownConfigKeyError):
    """A ``--cfg-options`` key inside a field the tools fill from a top-level variable."""


def _late_bound(parts, depth: int, parent: dict) -> Optional[str]:
    """The top-level variable that fills ``parent[parts[depth]]`` when it is an unset
    late-bound field (:mod:`tgrip.utils.grid_refs`, :mod:`tgrip.utils.semantic_refs`)."""
    from .semantic_refs import SEMANTIC_REF_TYPES
    key = parts[depth]
    if depth == 0 or parent.get(key) is not None:  # set (or no marker): an ordinary key
        return None
    if key in ('bev_grid', 'nms_kernel') and key in parent:
        return key
    if parts[:depth] == ['model', 'semantic_head'] and key == 'out_channels':
        return 'semantic_teacher'
    if parent.get('type') in SEMANTIC_REF_TYPES:
        return dict(teacher='semantic_teacher', embed_dim='semantic_teacher',
                    cache_root='semantic_cache.root',
                    threshold='semantic_iou_threshold').get(key)
    return None


def _example(top: str, rest: str) -> str:
    if top == 'semantic_teacher':
        return 'semantic_teacher.model_name'
    return f'{top}.{rest}' if rest else top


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
            top = _late_bound(parts, depth, node)
            if top is not None:
                field = '.'.join(parts[:depth + 1])
                rest = '.'.join(parts[depth + 1:])
                raise LateBoundKeyError(
                    f'--cfg-options key "{key}": {field} is filled by every tool from the '
                    f'top-level `{top}` (so that all its users agree); set that instead, e.g. '
                    f'--cfg-options {_example(top, rest)}=...')
            if part in node:
                node = node[part]
                continue
            if leaf and part == '_delete_':
                break
            candidates = list(node.keys())
            if leaf and depth > 0 and 'type' in node:
                # the type these options give the dict, else its own
                kind = options.get('.'.join(parts[:depth] + ['type']), node['type'])
                accepted = _constructor_arguments(kind)
                if accepted is None or part in accepted:
                    break
                candidates += sorted(accepted)
            if depth == 0:
                top_level = top_level or _runner_arguments()
                if leaf and part in top_level:
                    break
            near = nearest_name(part, candidates)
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
