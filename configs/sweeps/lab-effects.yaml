# What each effect of configs/lab.yaml costs: the effects switched on one after the other
# (cumulative; "(latency, untimed images)" is a detour: latency without image timestamps), for
# CL-HBVS and both baselines, over 5 seeds = 180 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-effects.yaml --workers 2
base: ../lab.yaml
name: lab-effects
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
effects:  # in order, each with what switches it off (the last case is lab.yaml itself)
  D̂_r desired: [trajectory.desired_through=truth]
  latency: [camera.latency_s=0.0]
  lens, K error: ["camera.distortion=[0, 0, 0, 0, 0]", calibration.focal_error_rel=0.0,
                  calibration.principal_point_error_px=0.0]
  Panda interface, joint noise and offsets: [robot.interface=ideal, robot.joint_noise_std_rad=0.0,
                                             robot.joint_offset_std_rad=0.0]
  q̇ differenced: [robot.joint_velocity=simulator]
  link errors: [robot.link_error_std_m=0.0]
  tag size and mount: [robot.tag.size_error_std_m=0.0, robot.tag.mount_error_std_m=0.0,
                       robot.tag.mount_error_std_deg=0.0]
  camera clock: [camera.clock_offset_s=0.0, camera.clock_drift_ppm=0.0]
  rolling shutter: [camera.readout_s=0.0]
  D̂_r by the calibration procedure: [calibration.source=perturbation]
detours:
  latency, untimed images: {after: latency, set: [camera.timestamps=false]}
grid:
  estimator.kind: [composite, fixed, gradient]
  seed: [0, 1, 2, 3, 4]
