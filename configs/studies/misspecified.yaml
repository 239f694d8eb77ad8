# The estimators' noise bound r at 0.5, 1, 2 and 4 times the true bound (1e-3) and their
# disturbance bound rho at 0.1, 1 and 10 times the paper's (1e-6), UBF against WIN
# (Experiment I, InCF). The paper's conclusion says WIN "would be useful in cases when the
# disturbance bounds are unknown", because it estimates them: this study tests that sentence,
# on WIN's bound estimates r_hat (against the true bound) and on what the wrong bounds do to
# each estimator (docs/studies.md).
#   ubfmpc sweep configs/studies/misspecified.yaml --jobs 2
#   ubfmpc report results/study-misspecified.h5 --out results/study-misspecified
configs: [../exp1.yaml]
estimators: [ubf, win]
costs: [incf]
seeds: "0:5"
grid:
  estimator.r: [[5.0e-4, 5.0e-4, 5.0e-4], [1.0e-3, 1.0e-3, 1.0e-3], [2.0e-3, 2.0e-3, 2.0e-3],
                [4.0e-3, 4.0e-3, 4.0e-3]]
  estimator.rho: [[1.0e-7, 1.0e-7, 1.0e-7, 1.0e-7, 1.0e-7, 1.0e-7],
                  [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6],
                  [1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]]
out: results/study-misspecified.h5
