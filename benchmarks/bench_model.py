"""The model update (A_c, B_c and ZOH, paper eq. 30) and one RK4 plant step (not a test).

The state is on Experiment I's reference, mid-way along the second segment (moving, so the
velocity-dependent terms of A_c are non-zero): ``x = [w(t), ẇ(t)]``. The plant input is the
recorded MPC move at the nearest step of the recording. Timed pieces:

- ``model_update``: ``zoh(*robot.linear_like(x), Ts)`` — what ``run_experiment`` times as
  ``timing/model``;
- ``linear_like`` and ``zoh`` alone;
- ``rk4_plant_step``: ``robot.step(x, u, Ts, substeps)`` with the config's 10 sub-steps
  (40 evaluations of the nonlinear model, eq. 29).
"""

from __future__ import annotations

import numpy as np

from bench_harness import Recording, Timing, median_time, record_closed_loop
from ubfmpc.config import build_plant, reference_of
from ubfmpc.discretize import zoh


def reference_state(rec: Recording) -> tuple[int, np.ndarray]:
    """(k, x) with x = [w(t_k), ẇ(t_k)] half-way through the second moving segment (or the last
    one, for a shorter path)."""
    ref = reference_of(rec.cfg)  # type: ignore[arg-type]
    a = ref.arrivals
    t_mid = a[min(1, a.size - 1)] - 0.5 * rec.cfg.reference.segment_time  # type: ignore[attr-defined]
    k = int(np.argmin(np.abs(ref.t - t_mid)))
    return k, np.concatenate([ref.w[k], ref.w_dot[k]])


def run(rec: Recording | None = None, reps: int = 5000, warmup: int = 200) -> dict[str, Timing]:
    """Timings of the model update, its two parts and one RK4 plant step."""
    rec = rec if rec is not None else record_closed_loop()
    cfg = rec.cfg
    robot = build_plant(cfg)[0]  # type: ignore[arg-type]
    Ts = rec.Ts
    k, x = reference_state(rec)
    u = rec.u[min(k, rec.steps - 1)]
    substeps = cfg.plant.integrator.substeps  # type: ignore[attr-defined]
    Ac, Bc = robot.linear_like(x)
    return {
        "model_update": median_time(lambda i: zoh(*robot.linear_like(x), Ts), reps, warmup),
        "linear_like": median_time(lambda i: robot.linear_like(x), reps, warmup),
        "zoh": median_time(lambda i: zoh(Ac, Bc, Ts), reps, warmup),
        "rk4_plant_step": median_time(lambda i: robot.step(x, u, Ts, substeps), reps, warmup),
    }


if __name__ == "__main__":
    for name, tm in run().items():
        print(f"{name:<16} {tm.median_us:8.2f} µs")
