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
  # assumed: a rolling shutter (the D435i's colour sensor, OV2740, has one) that reads its rows
  # over 20 ms of the 33-ms frame period
  readout_s: 0.02
  # assumed: the camera's stamps mapped to the robot's clock to within 2 ms (a host-side time
  # mapping such as RealSense's global time), and a clock 20 ppm fast (a quartz oscillator's
  # common ±20 ppm tolerance); the controller knows neither
  clock_offset_s: 0.002
  clock_drift_ppm: 20.0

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
  # q̇ differenced from the readings over a control period (no velocity sensor in the loop)
  joint_velocity: differenced
  # assumed: "a few tenths of a millimetre" of every joint origin, per axis (an arm whose
  # kinematics were never identified; its URDF is the controller's model)
  link_error_std_m: 2.0e-4
  tag:
    # assumed: a printed tag's scale, 0.1 % of its 0.2 m side (a laser printer, measured with
    # a ruler to ±0.2 mm), and a plate screwed to a printed bracket: 0.5 mm and 0.3° per axis
    size_error_std_m: 2.0e-4
    mount_error_std_m: 5.0e-4
    mount_error_std_deg: 0.3
