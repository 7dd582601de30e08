"""The detector's ``test_cfg`` check: inference switches only, the former rewrite keys refused
with the way to the optimisation step that replaced them."""
from tgrip.utils.names import did_you_mean

__all__ = ['check_test_cfg', 'MOVED_TEST_CFG_KEYS']

# former test_cfg keys of the CPU inference rewrites (now tgrip.apis.optimize_for_inference)
MOVED_TEST_CFG_KEYS = ('fold_bn', 'winograd', 'fast_gelu')
KNOWN_KEYS = ('semantic', )


def check_test_cfg(test_cfg: dict) -> dict:
    """``test_cfg`` checked (see ``TGRIP``), the former rewrite keys dropped when False.

    Raises:
        ValueError: a former rewrite key set to True, ``postprocess`` (its home is
            ``model.postprocess``) or an unknown key (with the nearest known one).
    """
    for key in MOVED_TEST_CFG_KEYS:
        value = test_cfg.pop(key, False)
        if value is not False:  # the advice: the optimisation step of the tools / apis
            raise ValueError(f'TGRIP: test_cfg.{key}={value!r} is no model switch: remove '
                             f'it and use `--optimize {key}` (tools/test.py, tools/stream.py)'
                             f' or tgrip.apis.init_model(..., optimize=dict({key}=True))')
    if 'postprocess' in test_cfg:  # one home for the post-processing settings
        raise ValueError('TGRIP: test_cfg.postprocess is not read; set model.postprocess '
                         '(e.g. --cfg-options model.postprocess.conf_threshold=0.2)')
    for key in test_cfg:
        if key not in KNOWN_KEYS:
            raise ValueError(f'TGRIP: unknown test_cfg key {key!r}{did_you_mean(key, KNOWN_KEYS)}'
                             f' (known: {", ".join(KNOWN_KEYS)})')
    return test_cfg
