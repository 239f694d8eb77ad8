# WIN's window length M: accuracy against step time (Experiment I). M = 20 is our choice; the
# paper does not publish its window.
#   ubfmpc sweep configs/studies/window.yaml --jobs 2
#   ubfmpc report results/study-window.h5 --out results/study-window
configs: [../exp1.yaml]
estimators: [win]
costs: [incf]
seeds: "0:5"
grid:
  estimator.win.window: [5, 10, 20, 40]
out: results/study-window.h5
