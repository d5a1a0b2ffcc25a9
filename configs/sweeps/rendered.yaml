# The paper experiment with features detected in rendered images beside the ideal camera's
# 0.2-px Gaussian noise, with d34 from D̂_r (as the paper) and the true d34: 3 cases × 5 seeds.
#   clhbvs sweep configs/sweeps/rendered.yaml --workers 2
base: ../paper.yaml
name: rendered
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [camera.log_images_every=0, trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  ideal, 0.2 px noise: []
  rendered, 2 grey levels: [camera.model=rendered]
  rendered, true d34: [camera.model=rendered, estimator.d34=truth]
grid:
  seed: [0, 1, 2, 3, 4]
