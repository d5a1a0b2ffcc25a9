# lab.yaml with the rendered camera: features detected in synthesised images (through the
# lab's distorted lens, 2 grey levels of noise, MJPEG at quality 80) instead of Gaussian pixel
# noise. CL-HBVS and the calibrated baseline, 5 seeds = 10 runs.
#   clhbvs sweep configs/sweeps/lab-rendered.yaml --workers 2
base: ../lab.yaml
name: lab-rendered
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [camera.model=rendered, camera.sensor.jpeg_quality=80, camera.log_images_every=0, trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  estimator.kind: [composite, fixed]
  seed: [0, 1, 2, 3, 4]
