# The estimators side by side on the paper's two experiments: the paper's UBF and WIN, the Kalman
# filter and the zonotope filter (ours), the same seeds and the InCF controller for all.
#   ubfmpc sweep configs/studies/estimators.yaml --jobs 2
#   ubfmpc report results/study-estimators.h5 --out results/study-estimators
# Variants of one estimator are a second sweep into the same archive (a grid over a key of one
# estimator's section would repeat the other estimators' runs), e.g. UBF's joint update and the
# zonotope at order 5 (docs/studies.md):
#   ubfmpc sweep configs/exp1.yaml configs/exp2.yaml --estimators ubf --costs incf --seeds 0:3 \
#     --grid estimator.ubf.update=joint --out results/study-estimators.h5 --jobs 2
#   ubfmpc sweep configs/exp1.yaml configs/exp2.yaml --estimators zono --costs incf --seeds 0:3 \
#     --grid estimator.zono.order=5 --out results/study-estimators.h5 --jobs 2
configs: [../exp1.yaml, ../exp2.yaml]
estimators: [ubf, win, kf, zono]
costs: [incf]
seeds: "0:3"
out: results/study-estimators.h5
