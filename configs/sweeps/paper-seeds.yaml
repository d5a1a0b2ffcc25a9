# The paper experiment as shipped (configs/paper.yaml: desired features through D̂_r, the
# reference image measured, as a lab has them) × the three methods × 7 seeds of the pixel noise
# and the calibration's error = 21 runs: the README's results table (clhbvs results).
#   clhbvs sweep configs/sweeps/paper-seeds.yaml --workers 2
base: ../paper.yaml
name: paper-seeds
grid:
  estimator.kind: [composite, fixed, gradient]
  seed: [0, 1, 2, 3, 4, 5, 6]
