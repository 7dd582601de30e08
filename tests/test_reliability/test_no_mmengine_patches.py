"""mmengine is extended through its registration points, never patched.

Checkpoint I/O registers a ``CheckpointLoader`` scheme and a file backend, and a hook decides what
goes into a checkpoint (``tgrip/utils/checkpoint/io_registration.py``). An AST walk of the
library, tools, projects and configs flags every assignment to (or ``setattr`` / ``delattr`` on)
an attribute of something imported from mmengine or mmcv.
"""
import ast
import os
import os.path as osp

import pytest

from conftest import REPO_ROOT

SCANNED = ('tgrip', 'tools', 'projects', 'configs')
PATCHED_LIBRARIES = ('mmengine', 'mmcv')


def _import_map(tree: ast.AST) -> dict:
    names = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                names[a.asname or a.name.split('.')[0]] = a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                names[a.asname or a.name] = f'{node.module}.{a.name}'
    return names


def _root_name(node):
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def patches(source: str, filename: str = '<src>') -> list:
    """``(line, 'name')`` for each attribute of an mmengine / mmcv object that ``source`` sets
    or deletes."""
    tree = ast.parse(source, filename=filename)
    imports = _import_map(tree)
    found = []

    def check(target, line):
        if not isinstance(target, ast.Attribute):
            return
        root = _root_name(target)
        origin = imports.get(root, '')
        if origin.split('.')[0] in PATCHED_LIBRARIES:
            found.append((line, f'{origin}{ast.unparse(target)[len(root):]}'))

    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            for target in node.targets:
                for t in (target.elts if isinstance(target, ast.Tuple) else [target]):
                    check(t, node.lineno)
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            check(node.target, node.lineno)
        elif isinstance(node, ast.Delete):
            for target in node.targets:
                check(target, node.lineno)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                node.func.id in ('setattr', 'delattr') and node.args:
            root = _root_name(node.args[0])
            origin = imports.get(root, '')
            if origin.split('.')[0] in PATCHED_LIBRARIES:
                found.append((node.lineno, f'{node.func.id}({origin}, ...)'))
    return found


def test_nothing_patches_mmengine():
    offenders, scanned = [], 0
    for top in SCANNED:
        for root, dirs, files in os.walk(osp.join(REPO_ROOT, top)):
            dirs[:] = [d for d in dirs if not d.startswith('.') and d != '__pycache__']
            for name in files:
                if not name.endswith('.py'):
                    continue
                path = osp.join(root, name)
                with open(path, encoding='utf-8') as f:
                    source = f.read()
                scanned += 1
                rel = osp.relpath(path, REPO_ROOT)
                offenders += [f'{rel}:{line}: {what}' for line, what in patches(source, rel)]
    assert scanned > 100, 'the walk found too few files: wrong root?'
    assert not offenders, 'mmengine / mmcv patched:\n' + '\n'.join(offenders)


@pytest.mark.parametrize('source', [
    'from mmengine.runner.checkpoint import CheckpointLoader\nCheckpointLoader.load = f',
    'import mmengine\nmmengine.runner.Runner.save_checkpoint = f',
    'from mmengine import runner as r\nr.Runner.x, y = 1, 2',
    'from mmengine.fileio import LocalBackend\nsetattr(LocalBackend, "put", f)',
    'import mmcv.transforms as T\ndel T.LoadImageFromFile.transform',
])
def test_the_walk_flags_each_patch(source):
    assert len(patches(source)) == 1


@pytest.mark.parametrize('source', [
    'from mmengine.runner.checkpoint import CheckpointLoader\n'
    'CheckpointLoader.register_scheme(prefixes="", loader=f, force=True)',
    'from mmengine.hooks import Hook\nclass H(Hook):\n    priority = "LOW"',
    'import torch\ntorch.backends.cudnn.benchmark = False',
    'from mmengine.hooks import Hook\nclass H(Hook):\n    def f(self):\n        self.x = 1',
])
def test_the_walk_passes_registrations(source):
    assert patches(source) == []
