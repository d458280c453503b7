"""Shared contracts, the lowest layer (numpy and the standard library only).

`maps` (the map image and grid), `config` (config dataclasses, checks, errors), `runio`
(run folders, atomic writes, hashing), `grid` (grid graphs and shortest paths) and `stats`
(paired tests). Every other layer may import this one; it imports none of them.
"""
