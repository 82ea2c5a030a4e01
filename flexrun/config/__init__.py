"""Run configuration: TOML files validated by pydantic v2 models.

- :mod:`~flexrun.config.schema`: the pydantic models (:class:`Config` and its tables);
- :mod:`~flexrun.config.load`: text -> dict -> preset -> overrides -> validated Config;
- :mod:`~flexrun.config.identity`: config hash, run id, TOML text;
- :mod:`~flexrun.config.jsonschema`: the JSON schema of a config.
"""

from flexrun.config.identity import config_hash, legacy_run_id, run_id, to_toml
from flexrun.config.jsonschema import json_schema
from flexrun.config.load import (
    apply_overrides,
    load_config,
    parse_config,
    parse_override,
    read_config_data,
)
from flexrun.config.schema import ATOL_MIN, DT_MIN, MAX_DEPTH, RTOL_MIN, Config, check_label

__all__ = ["Config", "load_config", "read_config_data", "parse_config", "apply_overrides",
           "parse_override", "config_hash", "legacy_run_id", "run_id", "to_toml", "json_schema",
           "check_label",
           "MAX_DEPTH", "DT_MIN", "RTOL_MIN", "ATOL_MIN"]
