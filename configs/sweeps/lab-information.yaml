# The lab profile (configs/lab.yaml: latency, lens and K̂ error, the Panda's interface, joint
# noise and offsets, the procedure calibration) with the paper's law, kind ml and the calibrated
# baseline, 5 seeds = 15 runs: what model errors the bound does not know cost each.
#   clhbvs sweep configs/sweeps/lab-information.yaml --workers 2
base: ../lab.yaml
name: lab-information
grid:
  estimator.kind: [composite, ml, fixed]
  seed: [0, 1, 2, 3, 4]
