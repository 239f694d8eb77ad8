# The estimator's noise bound r at 0.5, 1, 2 and 4 times the true bound (1e-3), UBF against WIN
# (Experiment I). The paper's conclusion says WIN "would be useful in cases when the disturbance
# bounds are unknown": this study tests that sentence.
#   ubfmpc sweep configs/studies/misspecified.yaml --jobs 2
#   ubfmpc report results/study-misspecified.h5 --out results/study-misspecified
configs: [../exp1.yaml]
estimators: [ubf, win]
costs: [incf]
seeds: "0:5"
grid:
  estimator.r: [[5.0e-4, 5.0e-4, 5.0e-4], [1.0e-3, 1.0e-3, 1.0e-3], [2.0e-3, 2.0e-3, 2.0e-3],
                [4.0e-3, 4.0e-3, 4.0e-3]]
out: results/study-misspecified.h5
