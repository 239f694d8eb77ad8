"""``--set key.path=value`` overrides, and the dotted-key view of nested config data: reading and
putting a key, merging a mapping into its section (as Hydra does), flattening."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from .errors import ConfigError
from .yaml_text import parse_yaml


def _get(data: dict[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict):
            return None
        node = node.get(part)
    return node


def _put(data: dict[str, Any], key: str, value: Any) -> None:
    *parents, last = key.split(".")
    node = data
    for part in parents:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            return  # a malformed section: field validation reports it
        node = child
    node[last] = value


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b.c=value"`` → (["a", "b", "c"], value parsed as YAML)."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([f"--set {item!r}: expected key.path=value, e.g. controller.horizon=20"])
    try:
        value = parse_yaml(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError([f"--set {item!r:.80}: the value is not valid YAML"]) from None
    except ConfigError as exc:
        raise ConfigError([f"--set {item!r:.80}: {p}" for p in exc.problems]) from None
    return key.strip().split("."), value


def override_item(key: str, value: Any) -> str:
    """``key=value`` as :func:`apply_overrides` reads it, the (plain) value as one-line YAML
    that reads back as exactly ``value`` (floats by their repr, NaN and ±inf as ``.nan``,
    ``.inf``)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30)
    return f"{key}=" + text.removesuffix("\n").removesuffix("\n...").strip()


def merged(old: Any, new: Any) -> Any:
    """``new`` laid over ``old``: a mapping over a mapping merges key by key (recursively, as
    Hydra does: ``controller={horizon: 6}`` keeps the section's other keys); anything else —
    a list, a number, null — replaces ``old`` whole."""
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return new
    return {**old, **{key: merged(old.get(key), value) for key, value in new.items()}}


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``--set key.path=value`` items to a (nested) dict; returns a new dict. A mapping
    value merges into the mapping it sets (:func:`merged`); other values replace."""
    data = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        node: Any = data
        for i, part in enumerate(path):
            last = i == len(path) - 1
            where = ".".join(path[: i + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(
                        [f"--set {item!r}: {where}: expected a list index 0…{len(node) - 1}"]
                    )
                key: int | str = int(part)
            elif isinstance(node, dict):
                key = part
                if not last and node.get(part) is None:
                    node[part] = {}
            else:
                raise ConfigError([f"--set {item!r}: {where}: the parent key is a value"])
            if last:
                node[key] = merged(node.get(key) if isinstance(node, dict) else node[key], value)
            else:
                node = node[key]
    return data


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted keys → leaf values (``{"controller.horizon": 10, …}``)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
