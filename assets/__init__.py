"""Data of the fourcnet package, installed as ``fourcnet_assets``: ``jackal/`` (the robot's
MJCF), ``worlds/`` (the world presets) and ``weights/`` (the trained networks).

Code finds them with `testbed.core.resources`, never by a path relative to a source file.
"""
