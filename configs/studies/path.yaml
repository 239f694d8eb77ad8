# Does our path explain why our RMSE(y) exceeds RMSE(x), where the paper's Table I has the
# opposite with InCF? Our turning points (ours: the paper publishes none) travel 0.30 m in x and
# 0.34 m in y. The second path is the first mirrored about the diagonal x = y (x and y of every
# turning point exchanged and ψ negated; the frame is symmetric about it, the arms' elbow sense
# is not), so it travels 0.34 m in x and 0.30 m in y. UBF and WIN, both costs, Experiment I. docs/reproduction.md reads this study.
#   ubfmpc sweep configs/studies/path.yaml --jobs 2
#   ubfmpc report results/study-path.h5 --out results/study-path
configs: [../exp1.yaml]
estimators: [ubf, win]
costs: [stcf, incf]
seeds: "0:5"
grid:
  reference.points:
    - [[0, 0, 0], [0.08, 0.05, 0.10], [0.08, -0.06, -0.10],
       [-0.06, -0.06, 0.05], [-0.07, 0.06, -0.05], [0, 0, 0]]
    - [[0, 0, 0], [0.05, 0.08, -0.10], [-0.06, 0.08, 0.10],
       [-0.06, -0.06, -0.05], [0.06, -0.07, 0.05], [0, 0, 0]]
out: results/study-path.h5
