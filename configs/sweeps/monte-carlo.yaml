# Monte Carlo on the paper experiment: 50 random initial estimates θ̂(0) at 20–100 % relative
# error from the truth × pixel noise {0, 0.5, 1} px = 150 runs of 100 s.
#   clhbvs sweep configs/sweeps/monte-carlo.yaml --workers 2
base: ../paper.yaml
name: monte-carlo
seed: 0
# the d34 scale effect and the desired features' calibration error are studied elsewhere:
# measure learning itself: the true d34 and the desired features through the true camera
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: ["estimator.d34=truth", "trajectory.desired_through=truth", trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  camera.pixel_noise_std_px: [0.0, 0.5, 1.0]
random:
  n: 50
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
