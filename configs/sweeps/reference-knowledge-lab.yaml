# What taking the reference image through the camera and orienting the path by the calibrated
# D̂_r (as a lab must) instead of the exact image and the true camera (the idealised study)
# costs, in lab.yaml (every lab effect, the procedure calibration): five ways (one averaging 30
# frames into the reference image) × 6 draws of the run's and the calibration's seeds = 30 runs.
#   clhbvs sweep configs/sweeps/reference-knowledge-lab.yaml --workers 2
base: ../lab.yaml
name: reference-knowledge-lab
seed: 21
cases:
  as a lab knows: []
  as a lab knows, 30 frames: [trajectory.reference_frames=30]
  exact reference image: [trajectory.reference_image=exact]
  path facing the true camera: [trajectory.orientation_from=truth]
  idealised: [trajectory.orientation_from=truth, trajectory.reference_image=exact]
random:
  n: 6
  draws:
    seed: {kind: integer, low: 0, high: 1000000}
    calibration.seed: {kind: integer, low: 0, high: 1000000}
