"""Experiment configuration (docs/configuration.md): the only package that imports pydantic and
yaml. One concept per module:

- :mod:`~ubfmpc.config.schema` — the YAML schema as frozen pydantic models (:class:`Config`),
  checked against the plant (its params, sizes and domain), and what a config builds once and
  hands on: :func:`build_plant`, :func:`reference_of`;
- :mod:`~ubfmpc.config.yaml_text` — reading YAML safely (:func:`parse_yaml`, :func:`read_yaml`);
- :mod:`~ubfmpc.config.overrides` — ``--set key.path=value`` and dotted keys;
- :mod:`~ubfmpc.config.errors` — :class:`ConfigError` and pydantic's errors as one-line problems;
- :mod:`~ubfmpc.config.load` — :func:`load_config`, :func:`validate_config`;
- :mod:`~ubfmpc.config.convert` — the config as the loop's numeric objects (:func:`loop_setup`).

The plant comes first: ``plant.model`` names it, its own schema validates ``plant.params``
(:data:`PLANT_PARAMS`; a user plant's factory validates its own), its ``defaults`` fill the
plant-sized keys (:data:`SIZED_KEYS`) left out, and every length is checked against its n, nu
and ny. Every problem is reported as one line naming the file, the key path, what was expected
and what was found, collected in a :class:`ConfigError`.
"""

from .convert import estimator_options, estimator_settings, loop_setup, mpc_settings, resolved_yaml
from .errors import ConfigError
from .load import load_config, validate_config
from .overrides import apply_overrides, flatten, merged, override_item, parse_override
from .schema import (
    ESTIMATOR_SECTIONS,
    PLANT_PARAMS,
    SIZED_KEYS,
    Config,
    build_plant,
    options_section,
    reference_of,
    resolved_dict,
    schema_order,
    varying_keys,
)
from .yaml_text import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    YAMLError,
    parse_yaml,
    read_yaml,
    to_yaml,
)

__all__ = [
    "ESTIMATOR_SECTIONS",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_NODES",
    "PLANT_PARAMS",
    "SIZED_KEYS",
    "Config",
    "ConfigError",
    "YAMLError",
    "apply_overrides",
    "build_plant",
    "estimator_options",
    "estimator_settings",
    "flatten",
    "load_config",
    "loop_setup",
    "merged",
    "mpc_settings",
    "options_section",
    "override_item",
    "parse_override",
    "parse_yaml",
    "read_yaml",
    "reference_of",
    "resolved_dict",
    "resolved_yaml",
    "schema_order",
    "to_yaml",
    "validate_config",
    "varying_keys",
]
