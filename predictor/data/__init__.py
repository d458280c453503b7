"""Datasets of fourcnet (paper Section V): the map-trajectory set D_MT and predicted maps D_PM.

- `DataPreset`: what a dataset holds; the built-in ones are ``predictor.presets.get_preset(
  name).data`` (``small``: 64 x 64 cells, 10,000 samples; ``paper``: 224 x 224, 75,000).
- `make_map_samples`, `generate`: draw samples on seeded terrains and write them in
  sha256-checked, memory-mappable shards with a manifest (resumable, parallel).
- `generate_predicted`: a predictor's output for every sample (D_PM).
- `MapDataset`: read a dataset back (``train``/``test`` split by map, batches, images).

Generate from the command line with ``fourcnet data generate --preset small --out DIR``.
"""

from predictor.data.generate import generate, make_map_samples, split_maps
from predictor.data.predicted import generate_predicted
from predictor.data.presets import DataPreset
from predictor.data.store import GENERATOR_VERSION, DatasetError, MapDataset, describe
from predictor.data.visibility import BeamTable, beam_table, observe_along, visible_cells

__all__ = [
    "GENERATOR_VERSION",
    "DataPreset",
    "DatasetError",
    "MapDataset",
    "BeamTable",
    "describe",
    "generate",
    "generate_predicted",
    "make_map_samples",
    "observe_along",
    "beam_table",
    "split_maps",
    "visible_cells",
]
