# What making the desired features through the calibrated D̂_r (a lab) instead of the truth costs:
# the paper experiment × both ways × the three methods × 7 seeds of the pixel noise = 42 runs.
#   clhbvs sweep configs/sweeps/desired-through.yaml --workers 2
base: ../paper.yaml
name: desired-through
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  trajectory.desired_through: [reference, truth]
  estimator.kind: [composite, fixed, gradient]
  seed: [0, 1, 2, 3, 4, 5, 6]
