# Where methods break: the paper's law (raw and with the regressor filter), kind ml with Q_e's
# pixels only and with all four corners, and the calibrated baseline, on the paper's excitation;
# the filtered law and kind ml also on excitations designed for them (`clhbvs design`, --data
# paper and --data ml: the latter is configs/information.yaml's). The same 10 random θ̂(0) and
# noise seeds × pixel noise {0, 0.25, 0.5, 1, 2} px × 7 methods = 350 runs of 100 s (d34 = truth
# for the paper's law, as configs/sweeps/monte-carlo.yaml: learning itself is measured).
#   clhbvs sweep configs/sweeps/information-methods.yaml --workers 2
base: ../paper.yaml
name: information-methods
seed: 0
set: ["estimator.d34=truth"]
cases:
  paper, raw: [estimator.regressor_filter_s=0.0]
  paper, filtered: []
  ml, Q_e only: [estimator.kind=ml, estimator.ml_points=qe]
  ml, four corners: [estimator.kind=ml]
  calibrated: [estimator.kind=fixed]
  paper, filtered, designed excitation: ["trajectory.excitation={until_s: 25.0, position_amplitude_m: [0.1739, 0.195, 0.2003], rotation_amplitude_deg: [17.79, 9.79, 17.34], frequency_hz: [0.1887, 0.1717, 0.0749]}"]
  ml, four corners, designed excitation: [estimator.kind=ml, "trajectory.excitation={until_s: 25.0, position_amplitude_m: [0.2357, 0.2234, 0.1145], rotation_amplitude_deg: [8.81, 22.52, 6.09], frequency_hz: [0.0888, 0.104, 0.0741]}"]
grid:
  camera.pixel_noise_std_px: [0.0, 0.25, 0.5, 1.0, 2.0]
random:
  n: 10
  draws:
    estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
    seed: {kind: integer, low: 0, high: 1000000}
