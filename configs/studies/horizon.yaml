# How does the prediction horizon N change tracking, smoothness and cost? (Experiment I)
# The paper uses N = 10; the other values are ours.
#   ubfmpc sweep configs/studies/horizon.yaml --jobs 2
#   ubfmpc report results/study-horizon.h5 --out results/study-horizon
configs: [../exp1.yaml]
estimators: [ubf, win]
costs: [stcf, incf]
seeds: "0:5"
grid:
  controller.horizon: [2, 5, 10, 20, 40]
out: results/study-horizon.h5
