# A double integrator, ẍ = u, measured in position: the UBF + InCF scheme on a linear plant.
# Every plant-sized key is given (only the paper's robot has defaults for them).
# Run:  ubfmpc run configs/double-integrator.yaml
name: double-integrator
seed: 0
sampling_period: 0.01            # Ts [s]
plant:
  model: lti                     # ẋ = A x + B u, y = C x (continuous time)
  params:
    A: [[0, 1], [0, 0]]
    B: [[0], [1]]
    C: [[1, 0]]
    state_names: [p, v]
    input_names: [a]
    output_names: [p]
    state_units: [m, m/s]
    input_units: [m/s^2]
    output_units: [m]
  x0: [0, 0]
sensor:
  noise_bound: [1.0e-3]          # r of the simulated measurement noise [m]
reference:
  points: [[0], [0.1], [-0.05], [0]]   # turning points of the position [m]
  segment_time: 1.0
  dwell: 0.5
  lead_in: 0.2
  tail: 0.5
estimator:
  kind: ubf
  rho: [1.0e-6, 1.0e-5]          # state disturbance bound [m, m/s]
  r: [1.0e-3]                    # measurement noise bound [m]
  prior_halfwidth: [1.0e-3, 1.0e-4]
controller:
  horizon: 10
  cost: incf
  q_yw: 1.0
  q_dy: 3.0
  q_u: 1.0e-3                    # Q_u inside the norm: weighs 1e-6 ‖u‖²
