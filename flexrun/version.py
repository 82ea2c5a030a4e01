"""Versions that identify results."""

__version__ = "0.1.0"
#: Bumped whenever a change to the physics or numerics changes results; part of every run id.
MODEL_VERSION = "1"
#: HDF5 result layout (docs/model.md, section 10); bumped by an incompatible change.
SCHEMA = 1
