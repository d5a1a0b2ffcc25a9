# Beyond the paper, 3: a camera knocked at 40 s; change detection + scale recovery against the
# paper's law, 5 seeds.
#   clhbvs sweep configs/sweeps/beyond/camera-bump.yaml --workers 2
base: ../../camera-bump.yaml
name: beyond-camera-bump
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  paper: [estimator.change_detection=false, estimator.scale_recovery=false]
  + change detection + scale recovery: []
grid:
  seed: [0, 1, 2, 3, 4]
