"""No loader in the library, tools, projects or configs bypasses the safe ones.

An AST walk resolves each call through the module's imports (``import pickle as p``,
``from mmengine import load``) and flags every call that can unpickle (or otherwise execute) a
file's content. Only the safe loaders themselves may make those calls.
"""
import ast
import os
import os.path as osp

import pytest

from conftest import REPO_ROOT

SCANNED = ('tgrip', 'tools', 'projects', 'configs')

# qualified callee -> why it can run a file's code
UNSAFE = {
    'pickle.load': 'unpickles', 'pickle.loads': 'unpickles', 'pickle.Unpickler': 'unpickles',
    '_pickle.load': 'unpickles', '_pickle.loads': 'unpickles',
    'torch.load': 'unpickles (use tgrip.utils.checkpoint.safe_torch_load)',
    'torch.serialization.load': 'unpickles',
    'mmengine.load': 'unpickles .pkl (use tgrip.utils.safe_pickle.load_info_file / json)',
    'mmengine.fileio.load': 'unpickles .pkl', 'mmengine.fileio.io.load': 'unpickles .pkl',
    'joblib.load': 'unpickles', 'dill.load': 'unpickles', 'dill.loads': 'unpickles',
    'cloudpickle.load': 'unpickles', 'cloudpickle.loads': 'unpickles',
    'pandas.read_pickle': 'unpickles', 'shelve.open': 'unpickles', 'marshal.load': 'code objects',
    'marshal.loads': 'code objects', 'yaml.load': 'arbitrary tags', 'yaml.unsafe_load': 'tags',
    'mmengine.config.Config.fromstring': 'runs Python (use config_from_text)',
    'mmengine.Config.fromstring': 'runs Python (use config_from_text)',
}
NUMPY_LOAD = ('numpy.load', )

# the safe loaders: the only places allowed to make these calls
ALLOWED = {
    ('tgrip/utils/safe_pickle.py', 'pickle.Unpickler'),
    ('tgrip/utils/checkpoint/safe_load.py', 'torch.load'),
}


def _import_map(tree: ast.AST) -> dict:
    names = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                names[a.asname or a.name.split('.')[0]] = a.name if a.asname else \
                    a.name.split('.')[0]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                names[a.asname or a.name] = f'{node.module}.{a.name}'
    return names


def _dotted(node) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return '.'.join(reversed(parts))
    return ''


def unsafe_calls(source: str, filename: str = '<src>') -> list:
    """``(line, callee, why)`` for each call in ``source`` that can run a file's content."""
    tree = ast.parse(source, filename=filename)
    imports = _import_map(tree)
    found = []

    def qualify(node):
        dotted = _dotted(node)
        if not dotted:
            return ''
        head, _, rest = dotted.partition('.')
        base = imports.get(head)
        if base is None:
            return ''
        return f'{base}.{rest}' if rest else base

    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Call):
            targets.append((node.func, node))
        elif isinstance(node, ast.ClassDef):
            targets += [(b, None) for b in node.bases]
        for func, call in targets:
            name = qualify(func)
            name = {'np.load': 'numpy.load'}.get(name, name)
            if name in UNSAFE:
                found.append((func.lineno, name, UNSAFE[name]))
            elif name in NUMPY_LOAD and call is not None and any(
                    k.arg == 'allow_pickle' and not (isinstance(k.value, ast.Constant)
                                                     and k.value.value is False)
                    for k in call.keywords):
                found.append((func.lineno, name, 'allow_pickle unpickles object arrays'))
    return found


def _sources():
    for top in SCANNED:
        for root, dirs, files in os.walk(osp.join(REPO_ROOT, top)):
            dirs[:] = [d for d in dirs if not d.startswith('.') and d != '__pycache__']
            for name in files:
                if name.endswith('.py'):
                    path = osp.join(root, name)
                    yield osp.relpath(path, REPO_ROOT).replace(os.sep, '/'), path


def test_no_loader_bypasses_the_safe_ones():
    offenders = []
    scanned = 0
    for rel, path in _sources():
        with open(path, encoding='utf-8') as f:
            source = f.read()
        scanned += 1
        for line, name, why in unsafe_calls(source, rel):
            if (rel, name) not in ALLOWED:
                offenders.append(f'{rel}:{line}: {name} ({why})')
    assert scanned > 100, 'the walk found too few files: wrong root?'
    assert not offenders, 'loads that bypass the safe loaders:\n' + '\n'.join(offenders)


def test_the_safe_loaders_are_where_the_allowlist_says():
    """The allowed exceptions exist (so the list cannot silently go stale)."""
    for rel, name in ALLOWED:
        with open(osp.join(REPO_ROOT, rel), encoding='utf-8') as f:
            assert any(n == name for _, n, _ in unsafe_calls(f.read(), rel)), (rel, name)


@pytest.mark.parametrize('source, callee', [
    ('import pickle\npickle.load(open("f", "rb"))', 'pickle.load'),
    ('import pickle as p\nx = p.loads(b"")', 'pickle.loads'),
    ('from pickle import Unpickler\nclass U(Unpickler):\n    pass', 'pickle.Unpickler'),
    ('import torch\ntorch.load("x.pth", weights_only=True)', 'torch.load'),
    ('import mmengine\nmmengine.load("infos.pkl")', 'mmengine.load'),
    ('from mmengine import load as L\nL("infos.pkl")', 'mmengine.load'),
    ('from mmengine.fileio import load\nload("infos.pkl")', 'mmengine.fileio.load'),
    ('import numpy as np\nnp.load("a.npy", allow_pickle=True)', 'numpy.load'),
    ('from mmengine.config import Config\nConfig.fromstring("x=1", ".py")',
     'mmengine.config.Config.fromstring'),
])
def test_the_walk_flags_each_unsafe_form(source, callee):
    assert [n for _, n, _ in unsafe_calls(source)] == [callee]


@pytest.mark.parametrize('source', [
    'import numpy as np\nnp.load("a.npy")',
    'import numpy as np\nnp.load("a.npy", allow_pickle=False)',
    'import json\njson.load(open("m.json"))',
    'def load(x):\n    return x\nload("infos.pkl")',
])
def test_the_walk_passes_safe_forms(source):
    assert unsafe_calls(source) == []
