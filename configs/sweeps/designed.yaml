# The paper's law (filtered, d34 = truth) and kind ml on the designed excitation of
# configs/paper-designed.yaml, 10 random θ̂(0) and noise seeds × pixel noise {0.25, 0.5, 1} px
# = 60 runs of 100 s: does the predicted bound (6.24 % → 0.96 % at 1 px) show in the errors?
#   clhbvs sweep configs/sweeps/designed.yaml --workers 2
base: ../paper-designed.yaml
name: designed
seed: 0
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: ["estimator.d34=truth", trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  paper, filtered: []
  ml, four corners: [estimator.kind=ml]
grid:
  camera.pixel_noise_std_px: [0.25, 0.5, 1.0]
random:
  n: 10
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
