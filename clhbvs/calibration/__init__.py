"""The lab's eye-to-hand calibration: the procedure in the simulated world (procedure.py), the
solver that sees only the lab's knowledge and the observations (solve.py), the per-lab cache
(cache.py) and the calibration.yaml file (file.py)."""
