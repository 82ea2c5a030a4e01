"""Small helpers shared by config, io, sweeps, compare, report and cli.

One module per concept, each written once:

- :mod:`flexrun.util.dotted` -- nested tables and arrays as ``{"links.0.EI": leaf}``.
- :mod:`flexrun.util.jsonsafe` -- plain JSON data from numpy values (the one NaN policy).
- :mod:`flexrun.util.tomlvalues` -- TOML literals (``--set``/``--param`` values) and the
  ``config_toml`` stored in a result file.
- :mod:`flexrun.util.timestamps` -- the UTC timestamp written to results and manifests.
- :mod:`flexrun.util.suggest` -- "did you mean" for misspelt keys and names.

None of them imports numpy, h5py or any other heavy module at import time.
"""

from flexrun.util.dotted import diff_flat, flatten
from flexrun.util.jsonsafe import json_safe
from flexrun.util.suggest import close_matches, did_you_mean
from flexrun.util.timestamps import utc_timestamp
from flexrun.util.tomlvalues import format_literal, parse_literal, parse_stored_config

__all__ = ["flatten", "diff_flat", "json_safe", "utc_timestamp", "parse_literal",
           "format_literal", "parse_stored_config", "close_matches", "did_you_mean"]
