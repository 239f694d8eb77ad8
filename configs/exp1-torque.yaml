# Experiment I with torque limits (ours, an extension beyond the paper): |u_i| <= 0.075 N m on
# every drive, hard. The unconstrained run peaks at 0.116 N m on the path's fastest segments; at
# 0.075 N m the box binds (some torque on its limit) at 24 % of the steps of UBF & InCF, 26 % of
# UBF & StCF, 30-34 % of WIN's, and rmse_y grows from ~1 to ~1.7 x 10^-3 m: the robot lags the
# reference where it accelerates fastest. docs/constraints.md.
#   ubfmpc run configs/exp1-torque.yaml
name: exp1-torque
seed: 0
sampling_period: 0.01                 # Ts [s]
plant:
  model: pkm4rrr                      # our 4-RRR; the paper's is a planar PKM, 4 in, 3 out (docs/robot.md §1)
  params: {b: 0.30, r_p: 0.10, l1: 0.25, l2: 0.25, m1: 0.5, m2: 0.4, mp: 2.0,
           J_m: 1.0e-5, N_g: 10.0, b_v: 0.0}
  x0: [0, 0, 0, 0, 0, 0]
  integrator: {method: rk4, substeps: 10}
  process_noise: null
sensor:
  noise_bound: [1.0e-3, 1.0e-3, 1.0e-3]
reference:
  points: [[0, 0, 0], [0.08, 0.05, 0.10], [0.08, -0.06, -0.10],
           [-0.06, -0.06, 0.05], [-0.07, 0.06, -0.05], [0, 0, 0]]
  segment_time: 2.0
  dwell: 0.2
  lead_in: 0.5
  tail: 0.5
  stop_at: null
  hold: 4.0
model:
  discretization: zoh
estimator:
  kind: ubf
  rho: [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6]
  r: [1.0e-3, 1.0e-3, 1.0e-3]
  prior_center: null                  # null: the prior box is centred on the true x0 (ours)
  prior_halfwidth: [1.0e-3, 1.0e-3, 1.0e-3, 1.0e-6, 1.0e-6, 1.0e-6]
  ubf: {update: paper, on_empty: inflate_r}
  win: {window: 20}
controller:
  horizon: 10
  cost: incf
  q_yw: 1.0
  q_dy: 3.0
  q_u: 1.0e-2
  u_max: null
  constraints:
    - {kind: input, max: 0.075}   # |u_k+j| <= 0.075 N m, j = 0 ... N-1, hard
  solver: auto                        # with input boxes alone: riccati (the interior point) at any N
