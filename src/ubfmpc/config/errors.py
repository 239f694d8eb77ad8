"""Configuration errors: :class:`ConfigError` (one line per problem) and pydantic's validation
errors as such lines, each naming the key path, what was expected and what was found."""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence

from pydantic import (
    ValidationError,
)


class ConfigError(ValueError):
    """One or more configuration problems; ``problems`` holds one line per problem."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


_UNION_TAG = re.compile(r"^(function-[\w-]+\[.*\]|list\[.*\]|float|int|str|none)$")


def _format_loc(loc: Sequence[int | str]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif _UNION_TAG.match(part):
            continue  # pydantic's names for union members and validators, not keys
        else:
            out += f".{part}" if out else part
    return out


def _error_lines(exc: ValidationError, prefix: str = "", keys: Sequence[str] = ()) -> list[str]:
    """One ``key: message (found …)`` line per problem of ``exc``; keys below ``prefix``; an
    unknown key is given the nearest of ``keys`` (every dotted key of the schema) as a hint."""
    lines = []
    for err in exc.errors():
        msg = str(err["msg"]).removeprefix("Value error, ")
        loc = _format_loc(err["loc"])
        if prefix:
            loc = f"{prefix}.{loc}" if loc else prefix
        if err["type"] == "extra_forbidden":
            near = difflib.get_close_matches(loc, list(keys), n=1, cutoff=0.7)
            hint = f"did you mean {near[0]}?" if near else "`ubfmpc validate` prints every key"
            msg = f"unknown key ({hint})"
        elif err["type"] == "missing":
            msg = "required key is missing"
        found = err.get("input")
        detail = ""
        if err["type"] not in ("extra_forbidden", "missing", "value_error") and not isinstance(
            found, dict
        ):
            detail = f" (found {found!r:.80})"
        # Cross-field checks name their own keys ("stop_at: …", "reference.points[2]: …"),
        # relative to the model they validate; one problem per line.
        for part in msg.split("\n"):
            key = re.match(r"^([A-Za-z_][\w.\[\]]*): ", part)
            where = loc
            if key:
                where = f"{loc}.{key.group(1)}" if loc else key.group(1)
                part = part[key.end() :]
            lines.append(f"{where + ': ' if where else ''}{part}{detail}")
    return lines


def _problems(exc: ValidationError, source: str, keys: Sequence[str] = ()) -> list[str]:
    return [f"{source}: {line}" for line in _error_lines(exc, keys=keys)]
