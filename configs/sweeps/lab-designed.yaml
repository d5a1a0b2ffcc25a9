# configs/sweeps/lab-bundle.yaml's 20 labs on the excitation designed for the nuisance bound
# (configs/lab-designed.yaml): kind bundle against the procedure calibration; 40 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-designed.yaml --workers 2
base: ../lab-designed.yaml
name: lab-designed
seed: 0
cases:
  kind bundle: [estimator.kind=bundle]
  calibrated: [estimator.kind=fixed]
random:
  n: 20
  draws:
    seed: {kind: integer, low: 0, high: 1000000}
    calibration.seed: {kind: integer, low: 0, high: 1000000}
