"""The zonotope filter in the tool: ``estimator.kind: zono`` in the closed loop, its archived set
(``estimator.zono.store_generators``) and the run-identity rule that keeps the new section out
of the ids of runs that do not use it (docs/archive.md, "Run identity")."""

from __future__ import annotations

import numpy as np
import pytest

import ubfmpc
from ubfmpc.archive import canonical_json, config_sha256, identity_config, load_run, run_id
from ubfmpc.config import resolved_dict

TOL = 1e-9  # rounding over a few hundred steps of states of size ≲ 1: what "inside" allows


def lti_config(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    rho: np.ndarray,
    r: np.ndarray,
    *,
    points: list[list[float]],
    segment_time: float,
    kind: str = "zono",
) -> dict:
    """A closed-loop lti run on the ``discrete`` plant (no model mismatch) whose estimator knows
    the true bounds: ``estimator.rho`` = ``plant.process_noise``, ``estimator.r`` =
    ``sensor.noise_bound``."""
    n = A.shape[0]
    return {
        "name": "zono-lti",
        "seed": 0,
        "sampling_period": 0.01,
        "plant": {
            "model": "lti",
            "params": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist()},
            "x0": [0.0] * n,
            "integrator": {"method": "discrete"},
            "process_noise": rho.tolist(),
        },
        "sensor": {"noise_bound": r.tolist()},
        "reference": {
            "points": points,
            "segment_time": segment_time,
            "dwell": 0.1,
            "lead_in": 0.05,
            "tail": 0.1,
        },
        "estimator": {
            "kind": kind,
            "rho": rho.tolist(),
            "r": r.tolist(),
            "prior_halfwidth": [0.01] * n,
        },
        "controller": {"horizon": 8, "cost": "incf", "q_yw": 1.0, "q_dy": 1.0, "q_u": 1e-2},
    }


def random_stable_lti(rng: np.random.Generator) -> dict:
    """n = 4…8 states, 1–2 inputs, 1–3 outputs (unit or dense rows of C), a continuous A with
    every eigenvalue's real part ≤ −0.2; bounds of a few mm and mm/s."""
    n, nu, ny = int(rng.integers(4, 9)), int(rng.integers(1, 3)), int(rng.integers(1, 4))
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    B = rng.standard_normal((n, nu))
    if rng.random() < 0.5:
        C = np.eye(n)[rng.choice(n, ny, replace=False)]
    else:
        C = rng.standard_normal((ny, n))
    rho, r = rng.uniform(1e-4, 1e-3, n), rng.uniform(1e-3, 5e-3, ny)
    points = [[0.0] * ny, rng.uniform(-0.05, 0.05, ny).tolist()]
    return lti_config(A, B, C, rho, r, points=points, segment_time=0.5)


def test_the_archived_box_holds_the_true_state_at_every_step_of_every_seed(tmp_path):
    """100 random stable lti systems (n = 4…8), one seed each, the discrete plant and the true
    bounds: x_lo ≤ x ≤ x_hi at every step of every run (the box the archive records, read back
    for every 25th); no event, enclosure rate 1."""
    for seed in range(100):
        cfg = random_stable_lti(np.random.default_rng(500 + seed))
        run = ubfmpc.run(cfg, seed=seed)
        assert run.status == "complete", run.error
        x, lo, hi = run.result.x, run.result.x_lo, run.result.x_hi
        inside = (lo - TOL <= x) & (x <= hi + TOL)
        assert inside.all(), (seed, np.argwhere(~inside)[:3])
        assert run.result.events_empty.sum() == 0
        np.testing.assert_array_equal(run.metrics["enclosure_rate"], 1.0)
        if seed % 25 == 0:  # the archive records this box
            stored = load_run(run.save(tmp_path / f"s{seed}.h5"), run.run_id).result
            assert stored is not None
            np.testing.assert_array_equal(stored.x_lo, lo)
            np.testing.assert_array_equal(stored.x_hi, hi)


def two_mass_config(kind: str, update: str = "paper") -> dict:
    """Two masses on springs (wall–m₁–m₂), light damping (ζ ≈ 0.01), force on m₂, positions
    measured; x = (p₁, p₂, v₁, v₂); a 20-s closed-loop run (2000 steps)."""
    k, c = 4.0, 0.02
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-2 * k, k, -2 * c, c], [k, -k, c, -c]])
    B, C = np.array([[0.0], [0.0], [0.0], [1.0]]), np.hstack((np.eye(2), np.zeros((2, 2))))
    rho, r = np.array([1e-5, 1e-5, 1e-4, 1e-4]), np.array([1e-3, 1e-3])
    points = [[0.0, 0.0], [0.02, 0.04], [-0.02, -0.03], [0.01, 0.02], [0.0, 0.0]]
    cfg = lti_config(A, B, C, rho, r, points=points, segment_time=5.0, kind=kind)
    cfg["estimator"]["prior_halfwidth"] = [0.05] * 4
    cfg["estimator"]["ubf"] = {"update": update}
    return cfg


def test_the_box_is_narrower_than_the_paper_mode_ubf_on_the_unmeasured_states():
    """The lightly damped two-mass system in the closed loop, 20 s: over the second half the
    velocities' mean box width of zono is below half of paper-mode UBF's (measured: ≈ 0.04), and
    the box holds the true state throughout."""
    runs = {kind: ubfmpc.run(two_mass_config(kind)) for kind in ("zono", "ubf")}
    widths = {}
    for kind, run in runs.items():
        assert run.status == "complete", run.error
        T = run.result.n_steps
        assert T >= 2000
        x, lo, hi = run.result.x, run.result.x_lo, run.result.x_hi
        assert ((lo - TOL <= x) & (x <= hi + TOL)).all(), kind
        widths[kind] = (hi - lo)[T // 2 :, 2:].mean(axis=0)
    ratio = widths["zono"] / widths["ubf"]
    print(f"velocities' mean box width, 2nd half, zono / paper UBF: {ratio}")
    assert np.all(ratio < 0.5)


def test_store_generators_archives_the_set_per_step(tmp_path):
    """``store_generators: true``: extras zono_centre (T, n) and zono_generators (T, n, order·n),
    written and read back bit for bit; each step's zonotope ⟨c_k, G_k⟩ has a hull that holds the
    reported box, its centre is the step's c; without the option there are no extras."""
    cfg = "configs/double-integrator.yaml"
    opts = {"estimator.kind": "zono", "estimator.zono.order": 3}
    plain = ubfmpc.run(cfg, set=opts)
    assert "zono_centre" not in plain.result.extras
    run = ubfmpc.run(cfg, set={**opts, "estimator.zono.store_generators": True})
    assert run.status == "complete", run.error
    T, n = run.result.x_hat.shape
    centre, G = run.result.extras["zono_centre"], run.result.extras["zono_generators"]
    assert centre.shape == (T, n) and G.shape == (T, n, 3 * n)
    band = np.abs(G).sum(axis=2)
    lo, hi = run.result.x_lo, run.result.x_hi
    assert np.all(centre - band <= lo + TOL) and np.all(hi <= centre + band + TOL)
    np.testing.assert_array_equal(G[0], np.pad(np.diag(G[0].diagonal()), ((0, 0), (0, 2 * n))))
    # the set changes nothing else: the same numbers as without it
    np.testing.assert_array_equal(run.result.x_hat, plain.result.x_hat)
    path = tmp_path / "zono.h5"
    run.save(path)
    stored = load_run(path, run.run_id)
    np.testing.assert_array_equal(stored.result.extras["zono_generators"], G)
    np.testing.assert_array_equal(stored.result.extras["zono_centre"], centre)


# --------------------------------------------------------------------------- run identity


def test_an_unused_estimator_section_at_its_defaults_is_not_hashed():
    """estimator.zono at its defaults in a ubf run is left out of the identity (the id is that of
    the config without the section: ubfmpc 0.2's); set away from its defaults, or used, it
    counts; ubf's and win's sections always count, as they did in 0.2."""
    base = resolved_dict(ubfmpc.config_of("configs/double-integrator.yaml"))
    assert base["estimator"]["zono"] == {"order": 20, "store_generators": False,
                                         "on_empty": "inflate_r"}  # fmt: skip
    without = {**base, "estimator": {k: v for k, v in base["estimator"].items() if k != "zono"}}
    assert identity_config(base) == without
    assert ubfmpc.Run(base, {}).run_id == run_id(canonical_json(without))

    def rid(**over: object) -> str:
        return ubfmpc.Run(resolved_dict(ubfmpc.config_of(base, over)), {}).run_id

    ids = {
        "ubf": rid(),
        "ubf, zono.order 10": rid(**{"estimator.zono.order": 10}),
        "zono": rid(**{"estimator.kind": "zono"}),
        "zono, order 10": rid(**{"estimator.kind": "zono", "estimator.zono.order": 10}),
        "ubf, win.window 10": rid(**{"estimator.win.window": 10}),
    }
    assert len(set(ids.values())) == len(ids), ids
    zono = resolved_dict(ubfmpc.config_of(base, {"estimator.kind": "zono"}))
    assert identity_config(zono) == zono  # the section of the estimator that runs counts
    assert (
        "win" in identity_config(base)["estimator"] and "ubf" in identity_config(zono)["estimator"]
    )


def test_the_stored_digest_is_the_run_ids_and_the_stored_config_is_whole(tmp_path):
    """The archive's config_sha256 is the digest the run id truncates (of the identity view),
    while config_json keeps the whole resolved config, estimator.zono included."""
    run = ubfmpc.run("configs/double-integrator.yaml", set={"reference.segment_time": 0.2})
    path = tmp_path / "di.h5"
    run.save(path)
    stored = load_run(path, run.run_id)
    assert stored.config_sha256[:16] == run.run_id
    assert stored.config_sha256 == config_sha256(canonical_json(identity_config(run.config)))
    import h5py

    with h5py.File(path, "r") as f:
        whole = f[f"runs/{run.run_id}"].attrs["config_json"]
    assert '"zono":{' in whole


@pytest.mark.parametrize("value", [0, 2.5, "ten"])
def test_a_bad_order_is_refused_at_its_key(value):
    with pytest.raises(ValueError, match=r"estimator\.zono\.order"):
        ubfmpc.config_of("configs/double-integrator.yaml", {"estimator.zono.order": value})


def test_the_estimation_band_figure_draws_the_zonotope_filter():
    """The report's estimation-band figure names every estimator it draws, zono included (it
    raised ValueError on a kind outside its list)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ubfmpc.paper import combo_label
    from ubfmpc.report.figures import _band_figure

    short = {"reference.points": [[0, 0, 0], [0.01, 0, 0]], "reference.segment_time": 0.2,
             "reference.lead_in": 0.02, "reference.tail": 0.02, "reference.dwell": 0.0}  # fmt: skip
    runs = {combo_label(kind, "incf"): ubfmpc.run("configs/exp1.yaml",
                                                  set={**short, "estimator.kind": kind}).result
            for kind in ("ubf", "zono")}  # fmt: skip
    fig = _band_figure(runs, "incf", 0)
    assert "zonotope filter's box" in fig.get_suptitle()
    plt.close(fig)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["zono", "ubf"])
def test_the_robot_on_the_discrete_plant_is_enclosed_at_every_step(kind):
    """The robot (short Exp. II runs) on the ``discrete`` plant, which steps the very A_k, B_k
    the estimator is handed, with process noise within the estimator's ρ: the box holds the true
    state at every step of every seed, ψ̇ included (it did not while the plant stepped the model
    at the true state: a mismatch of ≈ 7e-5 rad/s no set estimator is told about)."""
    base = {
        "plant": {"integrator": {"method": "discrete"}, "process_noise": [1.0e-6] * 6},
        "estimator": {"kind": kind},
        "reference": {"hold": 0.2, "segment_time": 0.6, "lead_in": 0.1},
    }
    for seed in range(8):
        run = ubfmpc.run("configs/exp2.yaml", set=base, seed=seed)
        assert run.status == "complete", run.error
        x, lo, hi = run.result.x, run.result.x_lo, run.result.x_hi
        inside = (lo - TOL <= x) & (x <= hi + TOL)
        assert inside.all(), (seed, np.argwhere(~inside)[:3])
