"""One contract test run over every registered estimator (``ESTIMATORS``): shapes, finiteness,
determinism, the box contains the point estimate, ``initial()`` is the prior, and the registry."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import typing

import numpy as np
import pytest

from ubfmpc.estimators import (
    ESTIMATORS,
    Estimate,
    EstimatorSettings,
    UBFOptions,
    WINOptions,
    make_estimator,
)

N_POS, NU, STEPS = 2, 3, 25


def contract_settings() -> EstimatorSettings:
    n = 2 * N_POS
    return EstimatorSettings(
        rho=np.full(n, 1e-3),
        r=np.full(N_POS, 1e-2),
        prior_lo=np.r_[np.full(N_POS, -0.1), np.full(N_POS, -0.5)],
        prior_hi=np.r_[np.full(N_POS, 0.2), np.full(N_POS, 0.5)],
        C=np.eye(N_POS, n),
    )


def contract_data(seed: int = 0):
    """A time-varying perturbed double-integrator model, inputs and measurements."""
    rng = np.random.default_rng(seed)
    s, n = contract_settings(), 2 * N_POS
    eye = np.eye(N_POS)
    A0 = np.block([[eye, 0.05 * eye], [0 * eye, eye]])
    x = rng.uniform(s.prior_lo, s.prior_hi)
    data = []
    for _ in range(STEPS):
        A = A0 + 1e-3 * rng.normal(size=(n, n))
        B = 0.05 * rng.normal(size=(n, NU))
        u = rng.normal(size=NU)
        x = A @ x + B @ u + rng.uniform(-s.rho, s.rho)
        data.append((u, A, B, s.C @ x + rng.uniform(-s.r, s.r)))
    return data


OPTIONS = {"win": {"window": 5}}  # a short window, so the contract run slides it
VARIANTS = [(kind, {}) for kind in sorted(ESTIMATORS)] + [
    ("ubf", {"update": "joint"}),
    ("win", {"solver": "highs"}),
]


def run(kind: str, kw: dict) -> list[Estimate]:
    options = ESTIMATORS[kind].Options(**{**OPTIONS.get(kind, {}), **kw})
    est = make_estimator(kind, contract_settings(), options)
    return [est.initial()] + [est.step(*d) for d in contract_data()]


@pytest.mark.parametrize(("kind", "kw"), VARIANTS, ids=[f"{k}-{kw}" for k, kw in VARIANTS])
def test_estimator_contract(kind: str, kw: dict) -> None:
    s = contract_settings()
    first, second = run(kind, kw), run(kind, kw)
    n, ny = s.n, s.ny
    np.testing.assert_array_equal(first[0].x_lo, s.prior_lo)
    np.testing.assert_array_equal(first[0].x_hi, s.prior_hi)
    np.testing.assert_array_equal(first[0].x_hat, 0.5 * (s.prior_lo + s.prior_hi))
    for a, b in zip(first, second, strict=True):
        for field in dataclasses.fields(Estimate):  # determinism: bit-identical
            va, vb = getattr(a, field.name), getattr(b, field.name)
            if field.name == "set":  # a set: the same kind, the same arrays
                assert type(va) is type(vb)
                for pa, pb in zip(dataclasses.astuple(va), dataclasses.astuple(vb), strict=True):
                    np.testing.assert_array_equal(pa, pb, err_msg=field.name)
            else:
                np.testing.assert_array_equal(va, vb, err_msg=field.name)
        # the set: its hull is the recorded box, its support along ±e_i the box's edges
        # (h(e_i) = max x_i over the set = the hull's upper edge), and it holds the centre
        eye = np.eye(n)
        np.testing.assert_allclose(a.set.support(eye), a.x_hi, rtol=0, atol=1e-12)
        np.testing.assert_allclose(-a.set.support(-eye), a.x_lo, rtol=0, atol=1e-12)
        assert a.set.contains(a.x_hat, tol=1e-12) and a.set.hull().contains(a.x_hat, tol=1e-12)
        for v in (a.x_hat, a.x_lo, a.x_hi):
            assert v.shape == (n,) and np.all(np.isfinite(v))
        assert np.all(a.x_lo <= a.x_hat) and np.all(a.x_hat <= a.x_hi)
        assert isinstance(a.events, int) and a.events >= 0
        if a.rho_hat is not None:
            assert a.rho_hat.shape == (n,) and np.all(np.isfinite(a.rho_hat))
        if a.r_hat is not None:
            assert a.r_hat.shape == (ny,) and np.all(np.isfinite(a.r_hat))


@pytest.mark.parametrize("kind", sorted(ESTIMATORS))
def test_initial_resets_the_estimator(kind: str) -> None:
    est = make_estimator(kind, contract_settings())
    data = contract_data()
    est.initial()
    once = [est.step(*d).x_hat for d in data[:5]]
    est.initial()
    again = [est.step(*d).x_hat for d in data[:5]]
    np.testing.assert_array_equal(once, again)


def test_registry_names_and_unknown_kind() -> None:
    assert {"ubf", "win", "kf"} <= set(ESTIMATORS)
    with pytest.raises(ValueError, match=r"known kinds: kf, ubf, win"):
        make_estimator("ekf", contract_settings())


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="rho: expected 4 values, got 3"):
        contract_settings().__class__(
            rho=np.ones(3),
            r=np.ones(2),
            prior_lo=np.zeros(4),
            prior_hi=np.ones(4),
            C=np.eye(2, 4),
        )
    with pytest.raises(ValueError, match="on_empty: expected one of 'inflate_r', 'skip', 'raise'"):
        UBFOptions(on_empty="ignore")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="window: expected a value ≥ 1, got 0"):
        WINOptions(window=0)
    with pytest.raises(ValueError, match=r"window: expected an integer, got 2\.5"):
        WINOptions(window=2.5)  # type: ignore[arg-type]


def test_the_config_schema_is_the_estimators_own_options() -> None:
    """estimator.kind lists the registry; estimator.<kind> is built from each Options class."""
    from ubfmpc.config import ESTIMATOR_SECTIONS, Config

    kinds = Config.model_fields["estimator"].annotation.model_fields["kind"].annotation
    assert set(typing.get_args(kinds)) == set(ESTIMATORS)
    for kind, section in ESTIMATOR_SECTIONS.items():
        options = ESTIMATORS[kind].Options
        assert set(section.model_fields) == {f.name for f in dataclasses.fields(options)}
        assert section().model_dump() == dataclasses.asdict(options())


TOY = """
import dataclasses
from dataclasses import dataclass, field
import numpy as np
import ubfmpc.estimators as registry
from ubfmpc.estimators.base import Estimate, prior_estimate
from ubfmpc.sets import Box


@dataclass(frozen=True)
class HoldOptions:
    widen: float = field(default=1.0, metadata={"doc": "factor on the prior box", "ge": 1.0})


class HoldPrior:  # a toy estimator: its module (here) and one registry line, nothing else
    Options = HoldOptions

    def __init__(self, settings, options=None):
        self.settings, self.options = settings, options or HoldOptions()

    def initial(self):
        return prior_estimate(self.settings)

    def step(self, u_prev, A, B, y):
        e = prior_estimate(self.settings)
        c, d = e.set.centre, self.options.widen * e.set.radius
        return Estimate(c, Box(c - d, c + d), 0)


registry.ESTIMATORS["hold"] = HoldPrior  # the one registry line

import ubfmpc

run = ubfmpc.run("configs/double-integrator.yaml",
                 set={"estimator.kind": "hold", "estimator.hold.widen": 2.0})
assert run.status == "complete", run.error
assert run.config["estimator"]["hold"] == {"widen": 2.0}
np.testing.assert_allclose(run.x_hi[-1] - run.x_lo[-1], 2.0 * (run.x_hi[0] - run.x_lo[0]))
try:
    ubfmpc.config_of("configs/double-integrator.yaml",
                     {"estimator.kind": "hold", "estimator.hold.widen": 0.5})
except ValueError as exc:
    assert "estimator.hold.widen" in str(exc), exc
else:
    raise AssertionError("widen < 1 was accepted")
print("ok")
"""


def test_a_toy_estimator_needs_its_module_and_one_registry_line():
    """A "hold the prior" estimator, registered before the config is imported, runs from a
    config with its own options section (checked against its declaration) and nothing else."""
    done = subprocess.run([sys.executable, "-c", TOY], capture_output=True, text=True, check=False)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-3000:]
