# A wall at a turning point (ours, an extension beyond the paper): Experiment I's first two
# segments, the second of which runs along x_TCP = 0.08 m, with the hard output constraint
# x_TCP ≤ 0.08 m right where the reference runs. A nominal controller plans up to the wall from
# its estimate and the true tool point crosses it whenever the estimate is off; `estimate` and
# `tube` tighten the wall by the estimator's set (docs/constraints.md, "Robust tightening").
# Axes: estimator × robust × the plant's integrator (rk4: the nonlinear robot, no guarantee;
# discrete: the model is the plant, where `tube` is guaranteed) × 10 seeds — 180 runs.
#   ubfmpc sweep configs/studies/corridor.yaml --jobs 2
#   ubfmpc report results/study-corridor.h5 --out results/study-corridor
configs: [../exp1.yaml]
estimators: [ubf, win, kf]
costs: [incf]
seeds: "0:10"
set:
  - "reference.points=[[0, 0, 0], [0.08, 0.05, 0.10], [0.08, -0.06, -0.10]]"
  - "controller.constraints=[{kind: output, upper: [0.08, .inf, .inf]}]"
grid:
  controller.robust: [none, estimate, tube]
  plant.integrator.method: [rk4, discrete]
out: results/study-corridor.h5
