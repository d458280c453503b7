"""Experimental methods: ablations and variants that a results table of docs/ measures.

They are registered through the same entry points as the core methods (pyproject.toml),
tagged ``experimental``; `fourcnet predictors` and `fourcnet planners` list them after the
core ones.
"""
