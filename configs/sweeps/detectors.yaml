# The paper experiment with the rendered camera, its tag's corners found by our detector or by
# ViSP 3.5's vpDetectorAprilTag (`make visp`), as configs/sweeps/rendered.yaml: 2 cases × 5 seeds.
#   clhbvs sweep configs/sweeps/detectors.yaml --workers 2
base: ../paper.yaml
name: detectors
set: [camera.model=rendered, camera.log_images_every=0, trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  clhbvs: [camera.detector=clhbvs]
  visp: [camera.detector=visp]
grid:
  seed: [0, 1, 2, 3, 4]
