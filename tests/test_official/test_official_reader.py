"""The authors' Lightning reader refuses a crafted file without running its code."""
import pytest

from tests.fixtures.checkpoints import malicious_checkpoint
from tgrip.official import OfficialCheckpointError, read_lightning_state_dict


def test_crafted_checkpoint_is_refused_by_the_lightning_reader(tmp_path):
    marker = tmp_path / 'ran'
    bad = malicious_checkpoint(tmp_path / 'evil.pth', marker)
    with pytest.raises(OfficialCheckpointError):
        read_lightning_state_dict(bad)
    assert not marker.exists(), 'authors\' Lightning reader ran the file\'s code'
