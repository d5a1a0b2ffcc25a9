"""Synthetic camera images of the tag plate and their feature detection (OpenCV ArUco/AprilTag)."""
