# A mass–spring–damper, m ẍ = −k x − c ẋ + f with m = 1 kg, k = 40 N/m, c = 2 N·s/m, measured in
# position: a plant that needs a steady force to hold a position (DC gain 1/k = 0.025 m/N).
# At the paper's weights (q_u = 0.01, so 1e-4 ‖f‖²) the MPC settles short of the reference;
# penalising the force's change instead removes the offset (docs/plants.md, "Offset"):
#   ubfmpc run configs/mass-spring-damper.yaml
#   ubfmpc run configs/mass-spring-damper.yaml --set controller.q_u=0 --set controller.q_du=0.01
name: mass-spring-damper
seed: 0
sampling_period: 0.01            # Ts [s]
plant:
  model: lti                     # ẋ = A x + B u, y = C x (continuous time)
  params:
    A: [[0, 1], [-40, -2]]       # [[0, 1], [−k/m, −c/m]]
    B: [[0], [1]]                # [0, 1/m]
    C: [[1, 0]]
    state_names: [p, v]
    input_names: [f]
    output_names: [p]
    state_units: [m, m/s]
    input_units: [N]
    output_units: [m]
  x0: [0, 0]
sensor:
  noise_bound: [1.0e-4]          # r of the simulated measurement noise [m]
reference:
  points: [[0], [0.05], [0.02]]  # turning points of the position [m]
  segment_time: 0.5
  dwell: 1.5
  lead_in: 0.1
  tail: 1.5
estimator:
  kind: ubf
  rho: [1.0e-6, 1.0e-5]          # state disturbance bound [m, m/s]
  r: [1.0e-4]                    # measurement noise bound [m]
  prior_halfwidth: [1.0e-4, 1.0e-4]
controller:
  horizon: 10
  cost: incf
