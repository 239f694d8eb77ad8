"""Reading YAML safely: size, depth and alias-expansion bounds, duplicate keys refused, YAML 1.2
exponent floats (``1e-3`` is a number) — for config and sweep files and ``--set`` values."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError

MAX_FILE_BYTES = 1 << 20
#: Largest number of values YAML aliases may add to a document by expanding (the values written
#: out are bounded by :data:`MAX_FILE_BYTES`).


MAX_NODES = 100_000
#: Deepest nesting of a YAML document.


MAX_DEPTH = 64

#: YAML 1.2 floats that YAML 1.1 (PyYAML) reads as strings: ``1e-3``, ``1E+5``, ``.5e2``.


_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 exponent floats, duplicate keys refused, and a bound
    on the expanded size and depth of the document (an alias bomb of a few hundred bytes
    otherwise expands to gigabytes)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, list | dict):
                continue  # unhashable: the base class says so
            if key in seen:
                first = seen[key].start_mark.line + 1
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"duplicate key {str(key)[:40]!r} (first at line {first}, again at line "
                    f"{key_node.start_mark.line + 1}); keep one",
                    key_node.start_mark,
                )  # fmt: skip
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def _expanded(node: yaml.Node) -> tuple[int, int]:
    """(nodes, depth) of ``node`` with every alias expanded, without expanding it; a
    :class:`ConfigError` when the aliases add more than :data:`MAX_NODES` nodes to those
    written out (an alias bomb), or it is nested deeper than :data:`MAX_DEPTH`."""
    memo: dict[int, tuple[int, int]] = {}

    def walk(n: yaml.Node, depth: int) -> tuple[int, int]:
        if depth > MAX_DEPTH:
            raise ConfigError([f"nested deeper than {MAX_DEPTH} levels; a config is flat"])
        if id(n) in memo:
            return memo[id(n)]
        if isinstance(n, yaml.MappingNode):
            children = [c for pair in n.value for c in pair]
        elif isinstance(n, yaml.SequenceNode):
            children = list(n.value)
        else:
            children = []
        size, deepest = 1, 1
        for c in children:
            cs, cd = walk(c, depth + 1)
            size, deepest = size + cs, max(deepest, cd + 1)
            if size > MAX_NODES + len(memo) + 1:  # beyond the nodes written out so far
                raise ConfigError(
                    [f"expands to more than {MAX_NODES} values beyond those written out "
                     "(YAML aliases: an alias bomb?); write the values out"]
                )  # fmt: skip
        memo[id(n)] = (size, deepest)
        return memo[id(n)]

    return walk(node, 0)


def parse_yaml(text: str) -> Any:
    """YAML text → Python values, bounded (:data:`MAX_NODES`, :data:`MAX_DEPTH`), duplicate
    keys refused, exponent floats read as floats (YAML 1.2). Raises ``yaml.YAMLError`` or
    :class:`ConfigError` (a bound)."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded(node)
        return loader.construct_document(node)
    except RecursionError:
        raise ConfigError([f"nested deeper than {MAX_DEPTH} levels; a config is flat"]) from None
    finally:
        loader.dispose()


def read_yaml(path: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file, with a :class:`ConfigError` for every failure."""
    if not path.is_file():
        what = "a directory, not a config file" if path.is_dir() else "no such config file"
        raise ConfigError([f"{path}: {what} (check the path)"])
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ConfigError(
            [f"{path}: {path.stat().st_size} bytes, larger than a config can be "
             f"({MAX_FILE_BYTES // 1024} KiB); is it the right file?"]
        )  # fmt: skip
    try:
        text = path.read_text(encoding="utf-8")
        data = parse_yaml(text)
    except UnicodeDecodeError:
        raise ConfigError([f"{path}: not a text file; expected a YAML config"]) from None
    except ConfigError as exc:
        raise ConfigError([f"{path}: {p}" for p in exc.problems]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None)
        detail = f": {problem}" if problem and "duplicate key" in str(problem) else ""
        raise ConfigError([f"{path}: not valid YAML{where}{detail}"]) from None
    if data is None:
        raise ConfigError([f"{path}: the file is empty; expected a YAML mapping of config keys"])
    if not isinstance(data, dict):
        raise ConfigError(
            [f"{path}: expected a YAML mapping of config keys, got {type(data).__name__}"]
        )
    return data


#: What a malformed YAML text raises (PyYAML's error), for callers that catch it.
YAMLError = yaml.YAMLError


def to_yaml(data: Any) -> str:
    """``data`` as YAML, keys in their given order, short lists inline."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
