"""The application layer: trial, study runner, recording, viewer, bridge and the ``fourcnet``
command. The only layer that imports both `planner` and `predictor`.
"""
