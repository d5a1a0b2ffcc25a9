# Monte Carlo on the paper experiment: 50 random initial estimates θ̂(0) at 20–100 % relative
# error from the truth × pixel noise {0, 0.5, 1} px = 150 runs of 100 s.
#   clhbvs sweep configs/sweeps/monte-carlo.yaml --workers 2
base: ../paper.yaml
name: monte-carlo
seed: 0
set: ["estimator.d34=truth"]   # the d34 scale effect is studied elsewhere: measure learning itself
grid:
  camera.pixel_noise_std_px: [0.0, 0.5, 1.0]
random:
  n: 50
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
