"""Verification helpers that ship with the package (parity with the authors' forward)."""
from .official_parity import (fixture_inputs, load_probe_fixture, probe_errors, rule_images,
                              rule_state_dict, run_probes)

__all__ = ['fixture_inputs', 'load_probe_fixture', 'probe_errors', 'rule_images',
           'rule_state_dict', 'run_probes']
