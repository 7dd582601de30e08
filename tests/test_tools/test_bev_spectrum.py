"""tools/analysis_tools/bev_spectrum.py: the patch-period peak of each BEV stage (where the
semantic PCA picture's stripes come from)."""
import json

import pytest
import torch

from fixtures.tools import load_tool
from tests.fixtures.teacher_fixtures import tool_args


def test_patch_peak_finds_a_pattern_of_the_period_on_its_axis_only():
    tool = load_tool('analysis_tools/bev_spectrum')
    torch.manual_seed(0)
    noise = torch.randn(8, 40, 40)
    stamp = torch.tensor([1.0, -0.5, 0.3, -0.8])  # one 4-cell pattern repeated along W
    striped = noise + 3 * stamp.repeat(10).view(1, 1, 40)
    assert tool.patch_peak(striped, 4, dim=2) > 20
    assert tool.patch_peak(striped, 4, dim=1) == pytest.approx(1.0, abs=0.5)
    assert tool.patch_peak(noise, 4, dim=2) == pytest.approx(1.0, abs=0.5)
    with pytest.raises(ValueError, match='no harmonics'):
        tool.patch_peak(torch.randn(2, 3, 3), 4, dim=1)


def test_the_temporal_module_adds_the_patch_pattern(demo_dataroot, tmp_path):
    """On the demo model (its own initialisation): the BEV encoder's map has no peak at the
    4-cell patch period, the temporal module's output and the semantic head's have one."""
    cache = str(tmp_path / 'semantic_cache')  # the sentence teacher's (text only: seconds)
    load_tool('create_semantic_gt').main(tool_args(demo_dataroot, cache,
                                                   config='configs/demo/demo_tgrip.py'))
    tool = load_tool('analysis_tools/bev_spectrum')
    out = tmp_path / 'spectrum.json'
    torch.manual_seed(0)
    tool.main(['configs/demo/demo_tgrip.py', '--out', str(out), '--cfg-options',
               f'test_dataloader.dataset.data_root={demo_dataroot}/',
               f'semantic_cache.root={cache}'])
    rows = {r['stage']: r for r in json.loads(out.read_text())['rows']}
    assert {'bev_encoder', 'temporal', 'semantic_head', 'semantic PCA (the picture)'} <= set(rows)
    assert max(rows['bev_encoder']['peak_h'], rows['bev_encoder']['peak_w']) < 2
    for stage in ('temporal', 'semantic_head'):
        assert max(rows[stage]['peak_h'], rows[stage]['peak_w']) > 3, rows[stage]


def test_missing_files_are_refused(tmp_path):
    tool = load_tool('analysis_tools/bev_spectrum')
    with pytest.raises(SystemExit):
        tool.parse_args([str(tmp_path / 'missing.py')])
