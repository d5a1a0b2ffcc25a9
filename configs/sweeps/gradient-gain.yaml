# A fair chance for the gradient baseline: its gain Γ = γI chosen by this sweep instead of
# reusing CL-HBVS's γ = 0.4 (paper config, 5 seeds each).
#   clhbvs sweep configs/sweeps/gradient-gain.yaml --workers 2
base: ../paper.yaml
name: gradient-gain
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [estimator.kind=gradient, trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  estimator.gamma: [0.4, 2.0, 10.0, 50.0, 250.0]
  seed: [0, 1, 2, 3, 4]
