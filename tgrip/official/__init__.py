"""The authors' released TGRIP checkpoints: read them safely, map them onto the official
compatibility model (``configs/official/``) and check its forward against theirs.

- :mod:`.reader`: the Lightning file, weights-only (inert stand-ins for its non-tensor objects,
  from the one allowlist :mod:`tgrip.utils.allowlist`);
- :mod:`.key_rules`: their keys onto ours, each dropped key with its reason;
- :mod:`.converter`: a whole file into an mmengine checkpoint (``tools/model_converters/
  tgrip_official_to_mmengine.py``);
- :mod:`.parity`: the rule weights and images, the probes of every stage and their errors
  against the stored fixtures in ``data/`` (``tools/model_converters/check_official_parity.py``).

It builds models and reads checkpoints, so it sits above :mod:`tgrip.models` and
:mod:`tgrip.utils`; nothing in those imports it.
"""
from .converter import (DEFAULT_CONFIGS, build_model_from_config, check_against_model,
                        convert_official_checkpoint, official_to_default)
from .key_rules import convert_official_state_dict, fit_spconv_layouts
from .parity import (MANIFEST, PROBE_FIXTURES, fixture_inputs, load_probe_fixture,
                     probe_errors, rule_images, rule_model, rule_state_dict, run_probes)
from .reader import OfficialCheckpointError, read_lightning_state_dict

__all__ = ['OfficialCheckpointError', 'read_lightning_state_dict', 'convert_official_state_dict',
           'fit_spconv_layouts', 'check_against_model', 'DEFAULT_CONFIGS',
           'build_model_from_config', 'official_to_default', 'convert_official_checkpoint',
           'MANIFEST', 'PROBE_FIXTURES', 'rule_state_dict', 'rule_images', 'rule_model',
           'load_probe_fixture', 'fixture_inputs', 'run_probes', 'probe_errors']
