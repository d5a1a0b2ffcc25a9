# A fair chance for the gradient baseline: its gain Γ = γI chosen by this sweep instead of
# reusing CL-HBVS's γ = 0.4 (paper config, 5 seeds each).
#   clhbvs sweep configs/sweeps/gradient-gain.yaml --workers 2
base: ../paper.yaml
name: gradient-gain
set: [estimator.kind=gradient]
grid:
  estimator.gamma: [0.4, 2.0, 10.0, 50.0, 250.0]
  seed: [0, 1, 2, 3, 4]
