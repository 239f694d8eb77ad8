# The measurement noise bound from 1e-4 to 1e-2 (m for x, y; rad for ψ), the simulated noise
# and the estimator's r together: how do tracking and estimation scale with the noise?
# (Experiment I; the paper's bound is 1e-3.)
#   ubfmpc sweep configs/studies/noise.yaml --jobs 2
#   ubfmpc report results/study-noise.h5 --out results/study-noise
configs: [../exp1.yaml]
estimators: [ubf, win]
costs: [incf]
seeds: "0:5"
zip:
  sensor.noise_bound: [[1.0e-4, 1.0e-4, 1.0e-4], [3.0e-4, 3.0e-4, 3.0e-4], [1.0e-3, 1.0e-3, 1.0e-3],
                       [3.0e-3, 3.0e-3, 3.0e-3], [1.0e-2, 1.0e-2, 1.0e-2]]
  estimator.r: [[1.0e-4, 1.0e-4, 1.0e-4], [3.0e-4, 3.0e-4, 3.0e-4], [1.0e-3, 1.0e-3, 1.0e-3],
                [3.0e-3, 3.0e-3, 3.0e-3], [1.0e-2, 1.0e-2, 1.0e-2]]
out: results/study-noise.h5
