"""Loading a config: a YAML file, or data, with overrides, validated into a :class:`Config`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import (
    ValidationError,
)

from ..plants import (
    add_search_path,
)
from .errors import ConfigError, _problems
from .overrides import apply_overrides
from .schema import Config, schema_order
from .yaml_text import read_yaml


def validate_config(
    data: dict[str, Any], source: str = "<config>", search_path: Sequence[str | Path] = ()
) -> Config:
    """Validate a config mapping; every problem becomes one line of a :class:`ConfigError`.

    ``search_path``: directories where a ``module:attr`` plant is looked for, besides the
    working directory (a config file's own directory)."""
    add_search_path(search_path)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_problems(exc, source, list(schema_order()))) from None


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """YAML file + ``--set key.path=value`` overrides → validated :class:`Config`."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    source = f"{path}" + (" (with --set)" if overrides else "")
    return validate_config(data, source, [path.parent])
