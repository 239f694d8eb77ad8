"""Options of a concept, declared once: frozen dataclasses whose fields carry their allowed values.

An estimator or a solver that has options of its own defines them as a frozen dataclass:

- a field typed ``Literal["a", "b"]`` may hold only those values;
- a field typed ``int`` or ``float`` may carry a lower bound in its metadata (``{"ge": 1}``);
- ``metadata={"doc": …}`` says what the field means (the config schema's description).

:func:`check_options` enforces that on construction (call it from ``__post_init__``), and the
config schema is built from the same declaration (:func:`ubfmpc.config.schema`), so the allowed
values are written once.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal


def option_types(cls: type) -> dict[str, Any]:
    """The fields of the options class ``cls`` and their types (annotations resolved)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def choices(cls: type, name: str) -> tuple[Any, ...]:
    """The values the ``Literal`` field ``name`` of the options class ``cls`` allows."""
    return typing.get_args(option_types(cls)[name])


def check_options(obj: Any) -> None:
    """Raise ``ValueError`` naming the field if a value of ``obj`` is not one its declaration
    allows (a ``Literal``'s values, the type ``int``/``float``/``bool``, the bound ``ge``)."""
    types = option_types(type(obj))
    for f in dataclasses.fields(obj):
        value, kind = getattr(obj, f.name), types[f.name]
        if typing.get_origin(kind) is Literal:
            allowed = typing.get_args(kind)
            if value not in allowed:
                choices = ", ".join(repr(a) for a in allowed)
                raise ValueError(f"{f.name}: expected one of {choices}, got {value!r}")
            continue
        if kind in (int, float) and (isinstance(value, bool) or not isinstance(value, kind | int)):
            raise ValueError(f"{f.name}: expected {'an integer' if kind is int else 'a number'}, "
                             f"got {value!r}")  # fmt: skip
        if kind is bool and not isinstance(value, bool):
            raise ValueError(f"{f.name}: expected true or false, got {value!r}")
        low = f.metadata.get("ge")
        if low is not None and value < low:
            raise ValueError(f"{f.name}: expected a value ≥ {low}, got {value!r}")
