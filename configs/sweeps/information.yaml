# Monte Carlo of configs/information.yaml (kind ml, four corners, the paper's excitation, joint
# centering): 50 random θ̂(0) at 20–100 % relative error × pixel noise
# {0, 0.25, 0.5, 1, 2} px = 250 runs of 100 s.
#   clhbvs sweep configs/sweeps/information.yaml --workers 2
base: ../information.yaml
name: information
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
seed: 0
grid:
  camera.pixel_noise_std_px: [0.0, 0.25, 0.5, 1.0, 2.0]
random:
  n: 50
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
