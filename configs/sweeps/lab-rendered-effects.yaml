# What the lab's arm, tag and timing effects cost when the features come from rendered images
# (configs/sweeps/lab-rendered.yaml: 0.05 px of corner noise, where biases show): switched on
# one after the other from lab.yaml without them, for CL-HBVS and the calibrated baseline,
# 5 seeds = 60 runs.
#   clhbvs sweep configs/sweeps/lab-rendered-effects.yaml --workers 2
base: ../lab.yaml
name: lab-rendered-effects
set: [camera.model=rendered, camera.sensor.jpeg_quality=80, camera.log_images_every=0, trajectory.reference_image=exact, trajectory.orientation_from=truth]
base_case: lab.yaml without the effects below
effects:  # in order, each with what switches it off (the last case is lab.yaml itself)
  q̇ differenced: [robot.joint_velocity=simulator]
  link errors: [robot.link_error_std_m=0.0]
  tag size and mount: [robot.tag.size_error_std_m=0.0, robot.tag.mount_error_std_m=0.0,
                       robot.tag.mount_error_std_deg=0.0]
  camera clock: [camera.clock_offset_s=0.0, camera.clock_drift_ppm=0.0]
  rolling shutter: [camera.readout_s=0.0]
grid:
  estimator.kind: [composite, fixed]
  seed: [0, 1, 2, 3, 4]
