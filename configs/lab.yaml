# yaml-language-server: $schema=schema.json
# The paper's experiment (Sec. IV) with what a real lab has: every simulated effect on at the
# defaults below. Each number says where it comes from; "assumed" marks the ones that no
# datasheet gives: measure yours and set them. What each costs: README, "A lab-faithful run".
extends: paper.yaml
name: lab

camera:
  pixel_noise_std_px: 0.2    # feature noise as the paper's detector (≈ its 0.4 px steady error)
  # assumed: exposure/readout of one frame period plus transfer and detection at 30 fps
  latency_s: 0.05
  timestamps: true           # images carry their exposure time (the estimator pairs by it)
  # assumed: a mild lens of a 55° camera, |k1| ≈ 0.1 as OpenCV calibrations of such lenses give
  distortion: [-0.10, 0.08, 0.0005, -0.0005, 0.0]

calibration:               # the paper's ViSP-calibrated D̂_r
  # D̂_r as a lab gets it: `clhbvs calibrate`'s procedure (15 poses, rendered images with this
  # camera's sensor effects, PnP with K̂, hand-eye; the arm's joint noise and offsets below)
  source: procedure
  poses: 15
  joint_noise_std_deg: 0.0057  # = robot.joint_noise_std_rad
  # assumed: 1σ of a 20-view checkerboard calibration (OpenCV's stdDeviationsIntrinsics)
  focal_error_rel: 0.003
  principal_point_error_px: 1.5
  distortion_error_rel: 0.05

robot:
  interface: libfranka       # 1-kHz stream, lowpass 100 Hz + limitRate (libfranka's limits)
  # assumed: encoder noise and joint zero offsets of an uncalibrated arm, 2e-4 rad ≈ 0.2 mm at
  # the 0.8 m reach (the Panda's datasheet repeatability is ±0.1 mm)
  joint_noise_std_rad: 1.0e-4
  joint_offset_std_rad: 2.0e-4
