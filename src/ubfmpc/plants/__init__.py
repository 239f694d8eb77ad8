"""Plants: the contract (:mod:`.base`), the paper's robot (:mod:`.pkm4rrr`), linear systems
(:mod:`.lti`) and a user's own plant loaded by ``module:attr``.

``plant.model`` in a config names a built-in (:data:`BUILTIN`) or a ``module:attr`` — a class or
factory called with ``plant.params`` as keywords. The module is imported with the config file's
directory and the working directory on ``sys.path`` (in every sweep worker too; a Dask worker on
another machine needs the module installed or on its path).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .base import Plant, PlantInfo, contract_problems, shape_problems, state_bound, stepper
from .lti import LTI
from .pkm4rrr import PKM, PKMParams


def _pkm(**params: float) -> PKM:
    return PKM(PKMParams(**params))


#: The built-in plants by ``plant.model`` name: factories taking the validated params.
BUILTIN: dict[str, Callable[..., Any]] = {"pkm4rrr": _pkm, "lti": LTI}

__all__ = [
    "BUILTIN",
    "LTI",
    "PKM",
    "Plant",
    "PlantInfo",
    "contract_problems",
    "fingerprint",
    "make_plant",
    "shape_problems",
    "state_bound",
    "stepper",
]


def is_user_plant(model: str) -> bool:
    """True for ``module:attr`` (a user's plant), False for a built-in name."""
    return ":" in model


def add_search_path(paths: Sequence[str | os.PathLike[str]]) -> None:
    """Put ``paths`` (and the working directory) on ``sys.path`` for ``module:attr`` plants."""
    for p in [*paths, os.getcwd()]:
        entry = str(Path(p).resolve())
        if entry not in sys.path:
            sys.path.append(entry)


def resolve(model: str) -> Callable[..., Any]:
    """The factory of ``model``: a built-in's, or the ``attr`` of ``module`` for ``module:attr``.

    Raises ``ValueError`` naming what cannot be found.
    """
    if not is_user_plant(model):
        if model not in BUILTIN:
            raise ValueError(
                f"unknown plant {model!r}; expected one of {', '.join(BUILTIN)} or "
                "`module:attr` (a class or factory of your own)"
            )
        return BUILTIN[model]
    module_name, _, attr = model.partition(":")
    if not module_name or not attr:
        raise ValueError(f"{model!r}: expected `module:attr`, e.g. `mypackage.plants:Pendulum`")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(
            f"cannot import module {module_name!r} ({exc}); put it beside the config file, in "
            "the working directory or install it"
        ) from None
    except Exception as exc:  # the user's module failed while importing
        raise ValueError(f"importing {module_name!r} failed: {type(exc).__name__}: {exc}") from None
    target: Any = module
    for part in attr.split("."):
        target = getattr(target, part, None)
        if target is None:
            raise ValueError(f"module {module_name!r} has no attribute {attr!r}")
    if not callable(target):
        raise ValueError(f"{model!r} is not a class or factory (not callable)")
    return target


def make_plant(model: str, params: Mapping[str, Any]) -> tuple[Any, PlantInfo]:
    """Build the plant ``model`` with ``params`` as keywords and check it keeps the contract.

    Returns the plant and its :class:`PlantInfo`. Raises ``ValueError`` with one message naming
    what is wrong (an unknown model, a failed import, bad params, a missing contract member).
    """
    factory = resolve(model)
    try:
        plant = factory(**dict(params))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"plant {model!r} rejected its params: {exc}") from None
    problems = contract_problems(plant)
    if problems:
        raise ValueError(f"plant {model!r} " + "; ".join(problems))
    return plant, PlantInfo.of(plant, model)


def fingerprint(model: str) -> str | None:
    """What identifies a user plant's code, for the run identity: ``module@sha256[:16]`` of its
    source file (or ``module==version`` of an installed distribution without a file);
    ``None`` for built-ins (their code is the package's own, versioned with it)."""
    if not is_user_plant(model):
        return None
    module_name = model.partition(":")[0]
    module = sys.modules.get(module_name) or importlib.import_module(module_name)
    source = getattr(module, "__file__", None)
    if source and Path(source).is_file():
        digest = hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16]
        return f"{module_name}@{digest}"
    top = module_name.split(".")[0]
    try:
        return f"{module_name}=={importlib.metadata.version(top)}"
    except importlib.metadata.PackageNotFoundError:
        return f"{module_name}@unknown"
