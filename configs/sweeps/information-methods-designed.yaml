# configs/sweeps/information-methods.yaml on the designed excitation of
# configs/information-designed.yaml (with its joint centering): the paper's law raw and
# filtered, kind ml with Q_e's pixels only and with all four corners, and the calibrated
# baseline; the same 5 random θ̂(0) and noise seeds × pixel noise {0, 0.25, 0.5, 1, 2} px ×
# 5 methods = 125 runs of 100 s (d34 = truth).
#   clhbvs sweep configs/sweeps/information-methods-designed.yaml --workers 2
base: ../information-designed.yaml
name: information-methods-designed
seed: 0
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: ["estimator.d34=truth", trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  paper, raw: [estimator.kind=composite, estimator.regressor_filter_s=0.0]
  paper, filtered: [estimator.kind=composite]
  ml, Q_e only: [estimator.ml_points=qe]
  ml, four corners: []
  calibrated: [estimator.kind=fixed]
grid:
  camera.pixel_noise_std_px: [0.0, 0.25, 0.5, 1.0, 2.0]
random:
  n: 5
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
