"""README.md and docs/*.md: every command is run somewhere, every link and named path exists.

A shell command in a code block of these pages is accepted when one of these holds:

- ``make demo`` runs it: ``tools/demo.py`` prints each step's command, and the page writes it the
  same way (the newest stage-2 checkpoint may be named by its file, e.g. ``..._epoch_4.pth``);
- it is ``make TARGET`` for a target of the Makefile, or a line the Makefile runs;
- a test runs it: :data:`RUN_BY_TESTS` names the test, which must exist and mention the tool;
- this file runs it: :data:`RUN_HERE` names the stored output it must reproduce;
- ``python -m pytest PATH ...`` with paths that exist (what ``make test`` runs);
- its code block starts with a marker comment (:data:`MARKERS`): it needs nuScenes, a GPU or the
  authors' checkpoint files. The config and tool paths of marked commands must still exist.

Python code blocks must compile. Relative links (and their ``#anchors``) must resolve, and the
``configs/``, ``tests/``, ``tools/``, ``tgrip/`` and ``projects/`` paths the pages name must
exist. The README stays within 200 lines and config comments within a quarter of the config
lines (the issue that set up the manual asks both).
"""
import fnmatch
import glob
import io
import os.path as osp
import re
import shlex
import subprocess
import sys
import tokenize

import pytest

from conftest import REPO_ROOT
from fixtures.tools import load_tool

PAGES = ['README.md'] + sorted(osp.relpath(p, REPO_ROOT)
                               for p in glob.glob(osp.join(REPO_ROOT, 'docs', '*.md')))
MARKERS = ('# needs nuScenes', '# needs a GPU', "# needs the authors' checkpoints")
SHELL = ('bash', 'sh', 'shell', 'console')
# pages other changes add; a link to one may dangle until it lands, then it is checked as any
PAGES_WRITTEN_ELSEWHERE = ()

# command (regular expression, from its start) -> the test that runs it: (file, function)
RUN_BY_TESTS = {
    r'python tools/stream\.py configs/demo/': (
        'tests/test_tools/test_stream.py', 'test_stream_tool_writes_pictures_and_latency'),
    r'python tools/benchmark\.py --model configs/demo/\S+ --metric ': (
        'tests/test_tools/test_benchmark_model.py', 'test_model_and_metric_sections'),
    r'python tools/benchmark\.py --model configs/demo/\S+ --gather-backward': (
        'tests/test_benchmarking/test_bench_train_step.py',
        'test_gather_backward_rows_interleave_the_backwards'),
    r'python tools/benchmark\.py --model configs/demo/\S+ --history-no-grad': (
        'tests/test_benchmarking/test_bench_train_step.py',
        'test_history_no_grad_rows_time_the_model_without_and_with_it'),
    r'python tools/benchmark\.py --model configs/demo/\S+ --no-streaming --modes network '
    r'--step-breakdown': (
        'tests/test_benchmarking/test_bench_train_step.py',
        'test_step_breakdown_times_every_part_per_batch_size'),
    r'python tools/deployment/export_onnx\.py ': (
        'tests/test_deployment/test_onnx_export.py', 'test_export_tool_cli'),
    r'python tools/test\.py \S+ \S+ --backend ': (
        'tests/test_deployment/test_backend_tools.py',
        'test_test_tool_backend_gives_the_torch_metrics'),
    r'python tools/stream\.py \S+ \S+ --scene \S+ --backend ': (
        'tests/test_deployment/test_backend_tools.py', 'test_stream_tool_on_the_streaming_graphs'),
    r'python tools/train\.py configs/demo/demo_baseline_(curve|long|curve_hires)\.py': (
        'tests/test_tools/test_demo_curve.py', 'test_train_tool_runs_the_curve_config'),
    r'python tools/analysis_tools/range_bands\.py configs/demo/': (
        'tests/test_tools/test_range_bands.py', 'test_the_whole_grid_band_is_the_metric'),
    r'python tools/analysis_tools/bev_spectrum\.py configs/demo/': (
        'tests/test_tools/test_bev_spectrum.py', 'test_the_temporal_module_adds_the_patch_pattern'),
    r'python tools/analysis_tools/numerics_check\.py': (
        'tests/test_tools/test_numerics_check.py',
        'test_pinned_numerics_give_the_same_bits_under_two_isa_settings'),
    r'python tools/model_converters/check_official_parity\.py ': (
        'tests/test_official/test_official_parity.py',
        'test_stage_parity_with_the_authors_forward_long_and_short'),
}
# (page, command regular expression) -> the stored output the command must print again
RUN_HERE = {
    ('docs/benchmarks.md', r"python -c 'from tgrip\.apis import init_model"):
        'docs/benchmarks/2026-12-24_parameters.txt',
    ('docs/benchmarks.md', r"python -c 'import collections, math"):
        'docs/benchmarks/2026-12-24_authors_parameters.txt',
}
PATH_RE = re.compile(r'(?<![\w./-])((?:configs|tests|tools|tgrip|projects)/[\w./{},*-]*)')
LINK_RE = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def read(page):
    with open(osp.join(REPO_ROOT, page), encoding='utf-8') as f:
        return f.read()


def code_blocks(text):
    """(language, lines, first line number) of every fenced code block."""
    blocks, lang, lines, start = [], None, [], 0
    for number, line in enumerate(text.split('\n'), 1):
        if line.startswith('```'):
            if lang is None:
                lang, lines, start = line[3:].strip() or '-', [], number + 1
            else:
                blocks.append((lang, lines, start))
                lang = None
        elif lang is not None:
            lines.append(line)
    return blocks


def shell_commands(lines):
    """(marked, commands): continuation lines joined, comments and blank lines dropped, each
    command re-quoted by ``shlex.join``."""
    marked, commands, pending, started = False, [], '', False
    for line in lines:
        stripped = line.strip()
        if not started and stripped.startswith('#'):
            marked |= stripped.startswith(MARKERS)
            continue
        if not stripped or (stripped.startswith('#') and not pending):
            continue
        started = True
        if stripped.endswith('\\'):
            pending += stripped[:-1] + ' '
            continue
        command = shlex.join(shlex.split(pending + stripped, comments=True))
        pending = ''
        if command:
            commands.append(command)
    return marked, commands


def demo_commands():
    """The commands ``make demo`` prints (checkpoint found at run time as a glob pattern)."""
    demo = load_tool('demo')
    original = demo.latest
    demo.latest = lambda pattern: pattern
    try:
        steps = demo.demo_steps(demo.parse_args([]))
        return [['python', f'tools/{tool}.py', *(argv() if callable(argv) else argv)]
                for _, tool, argv, _ in steps]
    finally:
        demo.latest = original


def makefile():
    """(targets, recipe commands with ``$(PY)`` as ``python`` and quiet flags dropped)."""
    targets, recipes = set(), []
    # a recipe line ending in a backslash continues on the next line
    for line in read('Makefile').replace('\\\n', ' ').split('\n'):
        match = re.match(r'^([\w.-]+):', line)
        if match:
            targets.add(match.group(1))
        elif line.startswith('\t'):
            recipes.append(normalise(line.strip().replace('$(PY)', 'python')))
    return targets, recipes


def normalise(command):
    """Tokens of a command without a timing wrapper, output redirection, a pipe or quiet flags."""
    tokens = shlex.split(command)
    if '|' in tokens:
        tokens = tokens[:tokens.index('|')]
    tokens = [t for t in tokens if t not in ('-q', '2>&1')]
    while tokens and tokens[0] in ('time', '/usr/bin/time', '-v'):
        tokens = tokens[1:]
    return tokens


def defines_test(path, name, mention):
    """Whether ``path`` defines ``def name(`` and its text names ``mention``."""
    full = osp.join(REPO_ROOT, path)
    if not osp.isfile(full):
        return False
    text = read(path)
    return re.search(rf'^def {name}\(', text, re.M) is not None and mention in text


def why_uncovered(command, page, demo, make_targets, make_recipes):
    """None when ``command`` is run somewhere (see the module docstring), else the reason."""
    tokens = normalise(command)
    if not tokens:
        return None
    if tokens[0] == 'make':
        missing = [t for t in tokens[1:] if t not in make_targets]
        return f'no Makefile target {missing}' if missing else None
    if tokens in make_recipes:
        return None
    for steps in demo:
        if len(steps) == len(tokens) and all(fnmatch.fnmatchcase(t, s)
                                             for t, s in zip(tokens, steps)):
            return None
    if tokens[:3] == ['python', '-m', 'pytest']:
        paths = [t for t in tokens[3:] if not t.startswith('-')]
        missing = [p for p in paths if not osp.exists(osp.join(REPO_ROOT, p))]
        return f'no test path {missing}' if missing else None
    joined = ' '.join(tokens)
    for pattern, (path, name) in RUN_BY_TESTS.items():
        if re.match(pattern, joined):
            tool = osp.splitext(osp.basename(tokens[1]))[0]
            if defines_test(path, name, tool):
                return None
            return f'{path}::{name} (named for it) does not exist or does not name {tool}'
    for (where, pattern), _ in RUN_HERE.items():
        if where == page and re.match(pattern, command):
            return None
    return ('neither run by make demo nor by a test; mark its block with one of '
            f'{MARKERS} if it needs one of them')


def expand_braces(path):
    match = re.search(r'\{([^{}]*)\}', path)
    if not match:
        return [path]
    return [p for part in match.group(1).split(',')
            for p in expand_braces(path[:match.start()] + part + path[match.end():])]


def missing_paths(text):
    """Repository paths named in ``text`` that match no file or folder."""
    missing = []
    for raw in PATH_RE.findall(text):
        path = raw.rstrip('.,:')
        for candidate in expand_braces(path):
            if not glob.glob(osp.join(REPO_ROOT, candidate)):
                missing.append(candidate)
    return missing


def slug(heading):
    """GitHub's anchor of a heading."""
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return text.replace(' ', '-')


def anchors(page):
    return {slug(line.lstrip('#')) for line in read(page).split('\n')
            if re.match(r'^#{1,6} ', line)}


def broken_links(page, text):
    broken = []
    for target in LINK_RE.findall(text):
        if re.match(r'^[a-z]+:', target):
            continue
        path, _, anchor = target.partition('#')
        dest = osp.normpath(osp.join(osp.dirname(page), path)) if path else page
        if not osp.exists(osp.join(REPO_ROOT, dest)):
            if dest not in PAGES_WRITTEN_ELSEWHERE:
                broken.append(target)
            continue
        if anchor and dest.endswith('.md') and anchor not in anchors(dest):
            broken.append(target)
    return broken


def uncovered_commands(page, text, demo, make_targets, make_recipes):
    """(line, command, reason) of every shell command of ``text`` that is not run anywhere."""
    found = []
    for lang, lines, start in code_blocks(text):
        if lang not in SHELL:
            continue
        marked, commands = shell_commands(lines)
        for command in commands:
            if marked:
                reason = None
            else:
                reason = why_uncovered(command, page, demo, make_targets, make_recipes)
            bad = missing_paths(command)
            if bad:
                reason = f'names missing paths {bad}'
            if reason:
                found.append((start, command, reason))
    return found


@pytest.fixture(scope='module')
def context():
    targets, recipes = makefile()
    return demo_commands(), targets, recipes


@pytest.mark.parametrize('page', PAGES)
def test_every_command_is_run_somewhere(page, context):
    bad = uncovered_commands(page, read(page), *context)
    assert not bad, '\n'.join(f'{page}:{line}: {cmd}\n    {why}' for line, cmd, why in bad)


@pytest.mark.parametrize('page', PAGES)
def test_python_blocks_compile(page):
    for lang, lines, start in code_blocks(read(page)):
        if lang == 'python':
            compile('\n'.join(lines), f'{page}:{start}', 'exec')


@pytest.mark.parametrize('page', PAGES)
def test_links_and_named_paths_exist(page):
    text = read(page)
    assert not broken_links(page, text), f'{page}: broken links {broken_links(page, text)}'
    assert not missing_paths(text), f'{page}: missing paths {missing_paths(text)}'


@pytest.mark.parametrize('key', sorted(RUN_HERE))
def test_stored_output_is_reproduced(key):
    page, pattern = key
    commands = [c for lang, lines, _ in code_blocks(read(page)) if lang in SHELL
                for c in shell_commands(lines)[1] if re.match(pattern, c)]
    assert len(commands) == 1, f'{page}: expected one command matching {pattern}'
    res = subprocess.run(shlex.split(commands[0].replace('python', sys.executable, 1)),
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    stored = [line for line in read(RUN_HERE[key]).split('\n')
              if line and not line.startswith('#')]
    assert res.stdout.split('\n')[:-1] == stored


def test_readme_is_short():
    assert len(read('README.md').split('\n')) <= 200


def test_config_comments_are_at_most_a_quarter_of_config_lines():
    lines = comments = 0
    for path in glob.glob(osp.join(REPO_ROOT, 'configs', '**', '*.py'), recursive=True):
        with open(path, encoding='utf-8') as f:
            source = f.read()
        lines += len(source.splitlines())
        comments += len({tok.start[0] for tok in tokenize.generate_tokens(
            io.StringIO(source).readline) if tok.type == tokenize.COMMENT})
    assert comments <= 0.25 * lines, f'{comments} of {lines} config lines carry comments'


def test_the_checks_catch_what_they_are_for(context):
    page = 'docs/example.md'
    text = '\n'.join([
        '[ok](../README.md#results) [bad](missing.md) [bad anchor](../README.md#no-such-heading)',
        '```bash', 'python tools/train.py configs/demo/demo_baseline.py --amp', '```',
        '```bash', '# needs nuScenes', 'python tools/train.py configs/baseline_long.py', '```',
        '```bash', '# needs a GPU', 'python tools/train.py configs/no_such_config.py', '```',
        '```bash', 'make demo', 'make no-such-target', '```',
        '```bash', 'python tools/make_demo_data.py --out data/demo --scenes 10 --samples 16 --workers 2 --skip-existing',
        '```',
    ])
    found = {cmd: why for _, cmd, why in uncovered_commands(page, text, *context)}
    assert set(found) == {'python tools/train.py configs/demo/demo_baseline.py --amp',
                          'python tools/train.py configs/no_such_config.py',
                          'make no-such-target'}, found
    assert 'missing paths' in found['python tools/train.py configs/no_such_config.py']
    assert broken_links(page, text) == ['missing.md', '../README.md#no-such-heading']
    assert missing_paths('see tests/test_docs/test_docs.py and configs/demo/demo_{tgrip,x}.py'
                         ) == ['configs/demo/demo_x.py']
    assert slug('Semantic metrics (`BEVSemanticMetric`, keys `sem/*`)') == \
        'semantic-metrics-bevsemanticmetric-keys-sem'
