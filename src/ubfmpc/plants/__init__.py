"""Plants: the contract (:mod:`.base`), the paper's robot (:mod:`.pkm4rrr`), linear systems
(:mod:`.lti`) and a user's own plant loaded by ``module:attr`` (:mod:`.user`).

``plant.model`` in a config names a built-in (:data:`BUILTIN`) or a ``module:attr`` — a class or
factory of the user's own module, called with ``plant.params`` as keywords. The module is
imported with the config file's directory and the working directory on ``sys.path`` (in every
sweep worker too; a Dask worker on another machine needs the module at the same path, or
installed as a declared plant); naming it runs its code, as running a script would.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .base import (
    PLANT_ERRORS,
    Plant,
    PlantInfo,
    contract_problems,
    default_state_bound,
    describe,
    shape_problems,
    state_bound,
    stepper,
)
from .lti import LTI
from .pkm4rrr import PKM, PKMParams
from .user import add_search_path, fingerprint_user, resolve_user


def _pkm(**params: float) -> PKM:
    return PKM(PKMParams(**params))


#: The built-in plants by ``plant.model`` name: factories taking the validated params.
BUILTIN: dict[str, Callable[..., Any]] = {"pkm4rrr": _pkm, "lti": LTI}

__all__ = [
    "BUILTIN",
    "LTI",
    "PKM",
    "PLANT_ERRORS",
    "Plant",
    "PlantInfo",
    "add_search_path",
    "contract_problems",
    "default_state_bound",
    "describe",
    "fingerprint",
    "make_plant",
    "shape_problems",
    "state_bound",
    "stepper",
]


def is_user_plant(model: str) -> bool:
    """True for ``module:attr`` (a user's plant), False for a built-in name."""
    return ":" in model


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
    return resolve_user(model)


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
    except PLANT_ERRORS as exc:
        raise ValueError(f"{model!r} failed to build: {describe(exc)}") from None
    try:
        problems = contract_problems(plant)
        info = PlantInfo.of(plant, model) if not problems else None
    except PLANT_ERRORS as exc:  # a property of the plant raised
        raise ValueError(
            f"plant {model!r} failed while its members were read: {describe(exc)}"
        ) from None
    if info is None:
        raise ValueError(f"plant {model!r} " + "; ".join(problems))
    return plant, info


def fingerprint(model: str) -> str | None:
    """What identifies a user plant's code, for the run identity (:func:`.user.fingerprint_user`:
    a hash of its module and the modules of the user's it imports, or an installed plant's
    version); ``None`` for built-ins (their code is the package's own, versioned with it)."""
    return fingerprint_user(model) if is_user_plant(model) else None
