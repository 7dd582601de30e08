"""tgrip.utils.names: the suggestion that the config, test_cfg and --optimize errors share."""
from tgrip.utils.names import did_you_mean, nearest_name


def test_the_nearest_known_name_is_suggested_and_a_far_one_is_not():
    known = ('fold_bn', 'winograd', 'fast_gelu')
    assert nearest_name('winogard', known) == 'winograd'
    assert did_you_mean('fast_gleu', known) == "; did you mean 'fast_gelu'?"
    assert nearest_name('semantic', known) is None and did_you_mean('semantic', known) == ''
    assert nearest_name(3, [1, 'x']) is None  # non-string names compare as text
