# The UBF + InCF scheme on a nonlinear plant of your own: the pendulum of pendulum.py,
# loaded by module:attr (this file's directory is on sys.path).
# Run:  ubfmpc run examples/pendulum.yaml
name: pendulum
sampling_period: 0.01
plant:
  model: "pendulum:Pendulum"     # class Pendulum in pendulum.py, called with params
  params: {length: 0.5, mass: 0.2, damping: 0.01}
  x0: [0.1, 0]                   # θ [rad], ω [rad/s]
sensor:
  noise_bound: [1.0e-3]          # [rad]
reference:
  points: [[0.1], [0.6], [-0.4], [0.0]]   # angles to swing to [rad]
  segment_time: 1.0
  dwell: 0.5
  lead_in: 0.2
  tail: 0.5
estimator:
  kind: ubf
  rho: [1.0e-5, 1.0e-3]          # the linear-like model is exact but frozen over a step
  r: [1.0e-3]
  prior_halfwidth: [1.0e-3, 1.0e-3]
controller:
  horizon: 10
  cost: incf
  q_u: 1.0e-3
