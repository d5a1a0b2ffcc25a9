# Beyond the paper, 2: metric scale recovered from R̂ against the paper's law with a 5 %-off d34
# prior (rendered camera), 5 seeds.
#   clhbvs sweep configs/sweeps/beyond/scale-recovery.yaml --workers 2
base: ../../scale-recovery.yaml
name: beyond-scale-recovery
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [camera.log_images_every=0, trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  estimator.scale_recovery: [false, true]
  seed: [0, 1, 2, 3, 4]
