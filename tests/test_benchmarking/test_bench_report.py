"""tgrip.benchmarking.machine: what a stored measurement records about its host."""
import os.path as osp

import pytest
import torch

from tgrip.benchmarking import machine
from tgrip.benchmarking.report import ISA_FLAGS


def test_machine_names_the_cpu_its_isa_flags_and_atens_capability():
    info = machine()
    assert info['cpu'] and info['cores'] >= 1 and info['torch'] == torch.__version__
    assert info['aten_capability'] == torch.backends.cpu.get_cpu_capability()
    assert set(info['isa']) <= set(ISA_FLAGS)
    if not osp.isfile('/proc/cpuinfo'):
        pytest.skip('no /proc/cpuinfo on this system: the ISA flags stay empty')
    # two independent sources agree: ATen picks its AVX-512 kernels only where the CPU has them
    if info['aten_capability'] == 'AVX512':
        assert {'avx512f', 'avx512bw', 'avx512vl', 'avx512dq'} <= set(info['isa'])
    if info['aten_capability'] in ('AVX2', 'AVX512'):
        assert {'avx2', 'fma'} <= set(info['isa'])
