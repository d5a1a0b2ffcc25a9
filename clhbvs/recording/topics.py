"""Every MCAP channel name, in one place (the Rerun entities are in rerun_log.py)."""

TICK = "/clhbvs/tick"
GROUND_TRUTH = "/clhbvs/ground_truth"
EVENTS = "/clhbvs/events"
TF = "/tf"
CAMERA_CALIBRATION = "/camera/calibration"
CAMERA_IMAGE = "/camera/image"
TAG_POSE = "/tag/pose"
ROBOT = "/robot"  # the Panda's meshes (a foxglove.SceneUpdate): Foxglove live only, not in the log
