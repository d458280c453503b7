"""The world layer: terrain, obstacles, the MuJoCo scene and Jackal, LiDAR, mapping, comms,
energy and the team simulation. It imports only `testbed.core`.

Only `physics`, `jackal` and `sim` import MuJoCo; the terrain, obstacle, mapping, comms and
energy modules are numpy, so the predictor's data generation can use them without MuJoCo.
"""
