# Which of our free choices (the paper publishes none of them) moves which cell of Table I?
# The platform's joint radius r_p (its rotational inertia ∝ r_p²), the platform mass, and the
# segment time (the speed of the motion); UBF, both costs, Experiment I. docs/reproduction.md
# reads this study.
#   ubfmpc sweep configs/studies/free-choices.yaml --jobs 2
#   ubfmpc report results/study-free-choices.h5 --out results/study-free-choices
configs: [../exp1.yaml]
estimators: [ubf]
costs: [stcf, incf]
seeds: "0:5"
grid:
  plant.params.r_p: [0.10, 0.15]
  plant.params.mp: [2.0, 4.0]
  reference.segment_time: [1.6, 2.0, 2.4]
out: results/study-free-choices.h5
