"""clhbvs: homography-based visual servoing with composite learning (CL-HBVS), simulated."""

__version__ = "0.1.0"
