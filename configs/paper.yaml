# The paper's sweep (Sec. IV-B): Experiments I and II × {UBF, WIN} × {StCF, InCF} × 10 seeds.
# `ubfmpc sweep` with no arguments runs this file; `make paper` then writes the report.
configs: [exp1.yaml, exp2.yaml]    # relative to this file
estimators: [ubf, win]
costs: [stcf, incf]
seeds: "0:10"
grid: {}                           # more axes, e.g. {controller.horizon: [5, 10, 20]}
set: []                            # overrides for every run, e.g. ["plant.integrator.substeps=20"]
out: results/paper/sweep.h5        # relative to the working directory (unlike configs)
