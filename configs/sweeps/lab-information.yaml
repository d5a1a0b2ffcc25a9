# The lab profile (configs/lab.yaml: latency, lens and K̂ error, the Panda's interface, joint
# noise and offsets, the procedure calibration) with the paper's law, kind ml and the calibrated
# baseline, 5 seeds × pixel noise {0.2 (the lab's), 0.5, 1, 2} px = 60 runs: what model errors
# the bound does not know cost each, and where the noise takes over.
#   clhbvs sweep configs/sweeps/lab-information.yaml --workers 2
base: ../lab.yaml
name: lab-information
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  estimator.kind: [composite, ml, fixed]
  camera.pixel_noise_std_px: [0.2, 0.5, 1.0, 2.0]
  seed: [0, 1, 2, 3, 4]
