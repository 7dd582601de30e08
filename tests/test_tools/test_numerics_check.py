"""Pinned CPU numerics (tgrip.process_env.pin_cpu_numerics, the demo's default): the first demo
training iterations and a generated dataroot give the same bits under two ISA settings (the
host's own and one limited to AVX2, as on an AVX2-only CPU), each in its own process
(tools/analysis_tools/numerics_check.py). On an AVX-512 host the native numerics give other
bits under the two settings, which shows the check can fail."""
import json
import os.path as osp

import pytest
import torch

from conftest import REPO_ROOT
from fixtures.tools import load_tool


def test_pinned_numerics_give_the_same_bits_under_two_isa_settings(demo_dataroot, tmp_path):
    tool = load_tool('analysis_tools/numerics_check')
    out = tmp_path / 'numerics.json'
    config = osp.join(REPO_ROOT, 'configs', 'demo', 'demo_baseline.py')
    assert tool.main(['--config', config, '--data-root', demo_dataroot, '--iters', '2',
                      '--out', str(out)]) == 0
    rows = {(r['numerics'], r['isa']): r for r in json.loads(out.read_text())['rows']}
    assert set(rows) == {(n, i) for n in ('native', 'pinned') for i in ('host', 'avx2')}
    assert all(r['trained'] for r in rows.values())  # the iterations changed the weights
    pinned = rows['pinned', 'host'], rows['pinned', 'avx2']
    assert all(r['reproducible'] and r['aten'] == 'AVX2' and r['threads'] == 2 for r in pinned)
    assert pinned[0]['sha256'] == pinned[1]['sha256']
    assert pinned[0]['data_sha256'] == pinned[1]['data_sha256']
    assert rows['native', 'avx2']['aten'] == 'AVX2'
    if torch.backends.cpu.get_cpu_capability() == 'AVX512':
        # the negative control: without the pin the host's AVX-512 kernels round otherwise
        # (on an AVX2-only host both native settings run the same code, so nothing to assert)
        assert rows['native', 'host']['aten'] == 'AVX512'
        assert not rows['native', 'host']['reproducible']
        assert rows['native', 'host']['sha256'] != rows['native', 'avx2']['sha256']


def test_pinning_after_torch_loaded_is_refused():
    import tgrip.process_env as process_env
    with pytest.raises(RuntimeError, match='already imported'):
        process_env.pin_cpu_numerics()


def test_bad_arguments_are_refused(tmp_path):
    tool = load_tool('analysis_tools/numerics_check')
    with pytest.raises(SystemExit):
        tool.parse_args(['--config', str(tmp_path / 'missing.py')])
    with pytest.raises(SystemExit):
        tool.parse_args(['--iters', '0'])


def test_the_environment_variable_pins_a_tool_started_alone():
    """TGRIP_NUMERICS=pinned before a tool's command: tgrip.process_env pins at import, so torch
    starts with the AVX2 kernels and 2 threads; an unknown value is refused."""
    import os
    import subprocess
    import sys
    code = ('import tgrip.process_env, os, torch; '
            'print(os.environ["MKL_CBWR"], torch.get_num_threads(), '
            'torch.backends.cpu.get_cpu_capability())')
    env = dict(os.environ, TGRIP_NUMERICS='pinned')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ['COMPATIBLE', '2', 'AVX2']
    bad = subprocess.run([sys.executable, '-c', 'import tgrip.process_env'],
                         env=dict(os.environ, TGRIP_NUMERICS='fast'), capture_output=True,
                         text=True)
    assert bad.returncode != 0 and "TGRIP_NUMERICS='fast'" in bad.stderr
