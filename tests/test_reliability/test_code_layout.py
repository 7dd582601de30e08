"""The layout of the code: file sizes, the floors of ``tgrip`` and its import cycles.

(a) Every ``.py`` file under tgrip/, tools/ and projects/ has at most ``MAX_LINES`` lines.
(b) Every import in tgrip/ (module level or inside a function: an AST walk sees both) goes to
    the importer's own top-level package or to one on a lower floor of ``FLOORS``.
(c) No import cycle among tgrip's modules, nor among its subpackages (the strongly connected
    components of the import graph, every import counted).

Each failure names the file, the line and the rule. Imports by name at run time (the registries'
``locations``, ``register_all_modules``) are how a registry finds its components and are not
imports here.
"""
import ast
import os
import os.path as osp
from collections import defaultdict
from typing import Dict, Iterable, Iterator, List, Sequence, Set, Tuple

from conftest import REPO_ROOT

MAX_LINES = 400
SIZED = ('tgrip', 'tools', 'projects')

# The floors of tgrip, bottom first. A unit is the package root ('tgrip': tgrip/__init__.py) or
# a top-level module or subpackage; it may import itself and the units of lower floors only, so
# units that share a floor do not import each other. The upper floors follow the data:
# dataset -> transforms -> preprocessor -> model -> post-processing -> metric.
FLOORS: Tuple[Tuple[str, ...], ...] = (
    # imports nothing of tgrip: the registries, data structures and nuScenes facts, pure geometry
    ('tgrip.version', 'tgrip.process_env', 'tgrip.registry', 'tgrip.structures',
     'tgrip.geometry'),
    # the package root (its version); config loading and late binding, safe loading, file IO
    ('tgrip', 'tgrip.utils'),
    # semantic teachers and their embedding cache
    ('tgrip.teachers', ),
    # dataset, converters, transforms (the semantic targets read the teachers' cache)
    ('tgrip.datasets', ),
    # preprocessor, network, losses, post-processing
    ('tgrip.models', ),
    # metrics
    ('tgrip.evaluation', ),
    # pictures of the outputs
    ('tgrip.visualization', ),
    # hooks, optimiser wrappers and schedulers of the runner
    ('tgrip.engine', ),
    # init_model, streaming, export, runtime backends
    ('tgrip.apis', ),
    # what tools/ measures and checks with: the benchmarks, the authors' forward parity
    ('tgrip.benchmarking', 'tgrip.official'),
)
FLOOR = {unit: level for level, units in enumerate(FLOORS) for unit in units}


def _py_files(top: str) -> Iterator[str]:
    """Repository-relative paths of the .py files under ``top``, sorted."""
    found = []
    for dirpath, dirnames, filenames in os.walk(osp.join(REPO_ROOT, top)):
        dirnames[:] = [d for d in dirnames if not d.startswith('.') and d != '__pycache__']
        found += [osp.relpath(osp.join(dirpath, f), REPO_ROOT).replace(os.sep, '/')
                  for f in filenames if f.endswith('.py')]
    return iter(sorted(found))


def _read(rel: str) -> str:
    with open(osp.join(REPO_ROOT, rel), encoding='utf-8') as f:
        return f.read()


def module_name(rel: str) -> str:
    """'tgrip/models/__init__.py' -> 'tgrip.models', 'tgrip/models/tgrip.py' ->
    'tgrip.models.tgrip'."""
    parts = rel[:-len('.py')].split('/')
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def imports_of(source: str, module: str, is_package: bool,
               modules: Set[str]) -> List[Tuple[str, int]]:
    """Every import of ``tgrip`` in ``source`` (at any depth of the tree) as (target, line).

    Relative imports are resolved against ``module``; ``from P import n`` targets ``P.n`` when
    that is a module of ``modules``, else ``P``.
    """
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split('.') if is_package else module.split('.')[:-1]
                base = base[:len(base) - (node.level - 1)]
                package = '.'.join(base + ([node.module] if node.module else []))
            else:
                package = node.module or ''
            targets = [f'{package}.{a.name}' if f'{package}.{a.name}' in modules else package
                       for a in node.names]
        else:
            continue
        found += [(t, node.lineno) for t in targets if t == 'tgrip' or t.startswith('tgrip.')]
    return found


def unit_of(module: str) -> str:
    """The floor unit of a module: 'tgrip' for the root, else 'tgrip.<top-level name>'."""
    return '.'.join(module.split('.')[:2])


def floor_violations(edges: Iterable[Tuple[str, int, str, str]],
                     floors: Dict[str, int]) -> List[str]:
    """Messages for the edges (file, line, importing module, imported module) that go to the
    same floor's other unit or up; and for units missing from ``floors``."""
    errors, unplaced = [], set()
    for rel, line, source, target in edges:
        a, b = unit_of(source), unit_of(target)
        for unit in (a, b):
            if unit not in floors and unit not in unplaced:
                unplaced.add(unit)
                errors.append(f'{rel}:{line}: floor table: {unit} has no floor (add it to '
                              'FLOORS where its imports put it)')
        if a == b or a not in floors or b not in floors:
            continue
        if floors[b] >= floors[a]:
            where = 'the same floor' if floors[b] == floors[a] else 'a higher floor'
            errors.append(f'{rel}:{line}: floor: {a} (floor {floors[a]}) imports {target}, on '
                          f'{where} ({b}, floor {floors[b]}); move what both need to a lower '
                          'floor')
    return errors


def strongly_connected(graph: Dict[str, Set[str]]) -> List[List[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def cycle_messages(edges: Sequence[Tuple[str, int, str, str]], what: str) -> List[str]:
    """One message per import cycle among the nodes of ``edges`` (file, line, from, to), with
    every import inside the cycle."""
    graph: Dict[str, Set[str]] = defaultdict(set)
    where: Dict[Tuple[str, str], str] = {}
    for rel, line, source, target in edges:
        if source != target:
            graph[source].add(target)
            where.setdefault((source, target), f'{rel}:{line}')
    errors = []
    for component in strongly_connected(graph):
        members = set(component)
        links = [f'{where[a, b]} ({a} -> {b})' for a in component for b in sorted(graph[a])
                 if b in members]
        errors.append(f'{links[0].split(" ")[0]}: {what} cycle: {", ".join(component)} import '
                      f'each other: {"; ".join(links)}')
    return errors


def _tgrip_edges() -> List[Tuple[str, int, str, str]]:
    """(file, line, importing module, imported module) for every import in tgrip/; the imported
    module is the nearest module of the tree (``tgrip.models.layers.X`` -> its module)."""
    files = {module_name(rel): rel for rel in _py_files('tgrip')}
    edges = []
    for module, rel in sorted(files.items()):
        is_package = rel.endswith('__init__.py')
        for target, line in imports_of(_read(rel), module, is_package, set(files)):
            while target not in files and '.' in target:
                target = target.rpartition('.')[0]
            if target in files and (rel, line, module, target) not in edges:
                edges.append((rel, line, module, target))
    return edges


def _package_of(module: str, packages: Set[str]) -> str:
    return module if module in packages else module.rpartition('.')[0]


# the real tree

def test_every_file_is_within_the_line_limit():
    errors = []
    for top in SIZED:
        for rel in _py_files(top):
            lines = len(_read(rel).splitlines())
            if lines > MAX_LINES:
                errors.append(f'{rel}:{lines}: file length: {lines} lines > {MAX_LINES} (split '
                              'it by concern)')
    assert not errors, '\n'.join(errors)


# test folders that stand for no package of tgrip: the tools, configs, projects, deployment
# (the exported graphs), docs and the cross-cutting reliability checks
NOT_MIRRORED = ('test_tools', 'test_deployment', 'test_docs', 'test_projects', 'test_reliability')


def test_test_folders_mirror_the_package():
    """tests/test_X/test_Y/ stands for tgrip/X/Y/: a test of a subpackage lives in its folder."""
    errors = []
    for root, dirs, _ in os.walk(osp.join(REPO_ROOT, 'tests')):
        rel = osp.relpath(root, osp.join(REPO_ROOT, 'tests'))
        parts = [] if rel == '.' else rel.split(os.sep)
        if not parts or parts[0] in NOT_MIRRORED or not all(p.startswith('test_') for p in parts):
            continue
        package = osp.join('tgrip', *(p[len('test_'):] for p in parts))
        if not osp.isdir(osp.join(REPO_ROOT, package)):
            errors.append(f'tests/{rel}: mirrors no package ({package} does not exist)')
    assert not errors, '\n'.join(errors)
    flat = [f for f in os.listdir(osp.join(REPO_ROOT, 'tests', 'test_models'))
            if f.startswith('test_') and f.endswith('.py') and f != 'test_tgrip.py']
    assert not flat, f'tests/test_models: {flat} belong in the folder of their subpackage'


def test_no_import_goes_up_a_floor():
    errors = floor_violations(_tgrip_edges(), FLOOR)
    units = {}
    for rel in _py_files('tgrip'):
        units.setdefault(unit_of(module_name(rel)), rel)
    errors += [f'{rel}:1: floor table: {unit} has no floor (add it to FLOORS where its imports '
               'put it)' for unit, rel in sorted(units.items()) if unit not in FLOOR
               and not any(f'floor table: {unit} has no floor' in e for e in errors)]
    errors += [f'tests/test_reliability/test_code_layout.py:1: floor table: {unit} is in FLOORS '
               'but not in tgrip/' for unit in sorted(set(FLOOR) - set(units))]
    assert not errors, '\n'.join(errors)


def test_no_import_cycle_between_modules():
    errors = cycle_messages(_tgrip_edges(), 'module')
    assert not errors, '\n'.join(errors)


def test_no_import_cycle_between_subpackages():
    """Subpackages (folders) as nodes; a package and its own subpackages are left out of each
    other's edges (a package's __init__ re-exports its children, which may use their parent's
    modules)."""
    packages = {module_name(rel) for rel in _py_files('tgrip') if rel.endswith('__init__.py')}
    edges = []
    for rel, line, source, target in _tgrip_edges():
        a, b = _package_of(source, packages), _package_of(target, packages)
        if not (a == b or a.startswith(b + '.') or b.startswith(a + '.')):
            edges.append((rel, line, a, b))
    errors = cycle_messages(edges, 'subpackage')
    assert not errors, '\n'.join(errors)


# the checks themselves, on made-up code

def test_imports_of_sees_function_local_and_relative_imports():
    source = ('import os\nimport tgrip.utils\nfrom . import sibling\n\n\n'
              'def f():\n    from ..layers import Conv\n    from tgrip import registry\n')
    modules = {'tgrip.models.heads.sibling', 'tgrip.models.layers', 'tgrip.registry'}
    found = imports_of(source, 'tgrip.models.heads.head', False, modules)
    assert found == [('tgrip.utils', 2), ('tgrip.models.heads.sibling', 3),
                     ('tgrip.models.layers', 7), ('tgrip.registry', 8)]
    # in a package's __init__, one dot is the package itself
    assert imports_of('from .x import y\n', 'tgrip.models', True, {'tgrip.models.x'}) == [
        ('tgrip.models.x', 1)]


def test_floor_violations_name_file_line_and_rule():
    floors = {'tgrip.utils': 1, 'tgrip.geometry': 1, 'tgrip.teachers': 2}
    edges = [('tgrip/teachers/a.py', 3, 'tgrip.teachers.a', 'tgrip.utils.b'),   # down: fine
             ('tgrip/utils/b.py', 7, 'tgrip.utils.b', 'tgrip.teachers.a'),      # up
             ('tgrip/utils/c.py', 9, 'tgrip.utils.c', 'tgrip.geometry.d'),      # same floor
             ('tgrip/utils/e.py', 2, 'tgrip.utils.e', 'tgrip.utils.b'),         # own unit: fine
             ('tgrip/newpkg/f.py', 4, 'tgrip.newpkg.f', 'tgrip.utils.b')]       # no floor
    errors = floor_violations(edges, floors)
    assert len(errors) == 3, errors
    assert errors[0].startswith('tgrip/utils/b.py:7: floor: tgrip.utils (floor 1) imports '
                                'tgrip.teachers.a, on a higher floor')
    assert errors[1].startswith('tgrip/utils/c.py:9: floor:') and 'the same floor' in errors[1]
    assert errors[2].startswith('tgrip/newpkg/f.py:4: floor table: tgrip.newpkg has no floor')


def test_cycles_are_found_with_their_imports():
    edges = [('a.py', 1, 'a', 'b'), ('b.py', 2, 'b', 'c'), ('c.py', 3, 'c', 'a'),
             ('c.py', 4, 'c', 'd'), ('d.py', 5, 'd', 'e'), ('e.py', 6, 'e', 'd'),
             ('f.py', 7, 'f', 'a')]
    assert strongly_connected({'x': {'y'}, 'y': set()}) == []
    errors = cycle_messages(edges, 'module')
    assert len(errors) == 2, errors
    by_members = {e.split(' cycle: ')[1].split(' import ')[0]: e for e in errors}
    assert set(by_members) == {'a, b, c', 'd, e'}
    assert 'a.py:1 (a -> b)' in by_members['a, b, c'] and 'c.py:3 (c -> a)' in by_members[
        'a, b, c'] and 'f.py' not in by_members['a, b, c']
    assert by_members['d, e'].startswith('d.py:5: module cycle:')
