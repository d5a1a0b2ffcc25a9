# What each effect of configs/lab.yaml costs: the effects switched on one after the other
# (cumulative; "untimed images" is a detour: latency without image timestamps), for CL-HBVS and
# both baselines, over 5 seeds = 105 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-effects.yaml --workers 2
base: ../lab.yaml
name: lab-effects
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
cases:
  ideal: [trajectory.desired_through=truth, camera.latency_s=0.0, "camera.distortion=[0, 0, 0, 0, 0]",
          calibration.focal_error_rel=0.0, calibration.principal_point_error_px=0.0,
          robot.interface=ideal, robot.joint_noise_std_rad=0.0, robot.joint_offset_std_rad=0.0,
          calibration.source=perturbation]
  + D̂_r desired: [camera.latency_s=0.0, "camera.distortion=[0, 0, 0, 0, 0]",
          calibration.focal_error_rel=0.0, calibration.principal_point_error_px=0.0,
          robot.interface=ideal, robot.joint_noise_std_rad=0.0, robot.joint_offset_std_rad=0.0,
          calibration.source=perturbation]
  + latency: ["camera.distortion=[0, 0, 0, 0, 0]", calibration.focal_error_rel=0.0,
          calibration.principal_point_error_px=0.0, robot.interface=ideal,
          robot.joint_noise_std_rad=0.0, robot.joint_offset_std_rad=0.0,
          calibration.source=perturbation]
  + latency, untimed images: ["camera.distortion=[0, 0, 0, 0, 0]", calibration.focal_error_rel=0.0,
          calibration.principal_point_error_px=0.0, robot.interface=ideal,
          robot.joint_noise_std_rad=0.0, robot.joint_offset_std_rad=0.0,
          calibration.source=perturbation, camera.timestamps=false]
  + lens, K error: [robot.interface=ideal, robot.joint_noise_std_rad=0.0,
          robot.joint_offset_std_rad=0.0, calibration.source=perturbation]
  + Panda interface: [calibration.source=perturbation]
  + D̂_r by the calibration procedure (all = lab.yaml): []
grid:
  estimator.kind: [composite, fixed, gradient]
  seed: [0, 1, 2, 3, 4]
