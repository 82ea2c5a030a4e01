"""The identity of a config: its hash, the run id, and its TOML text."""

from __future__ import annotations

import hashlib
import json

from flexrun.config.schema import DEFLECTION_LIMIT, RATE_LIMIT, Config, MetricsConfig
from flexrun.version import MODEL_VERSION

__all__ = ["config_hash", "legacy_run_id", "run_id", "to_toml"]


#: Fields of the physics beyond the paper whose default is "absent": written out with their
#: default value they mean the paper's model, so they are left out of the hash (a config
#: that writes ``gravity = [0, 0]`` is the same run as one that leaves it out).
_NO_OP = {"gravity": [0.0, 0.0], "kinematics": "linear"}
_NO_OP_METRICS = {"deflection_limit": DEFLECTION_LIMIT, "rate_limit": RATE_LIMIT}


def _canonical(data: dict, *, legacy: bool = False) -> str:
    data = {k: v for k, v in data.items()
            if k not in ("name", "sweep") and (legacy or not (k in _NO_OP and v == _NO_OP[k]))}
    metrics = data.get("metrics")
    if isinstance(metrics, dict) and not legacy:
        kept = {k: v for k, v in metrics.items()
                if not (k in _NO_OP_METRICS and v == _NO_OP_METRICS[k])}
        if kept != metrics:
            # a [metrics] table written only for the default limits is no table at all
            data["metrics"] = kept
            if kept == MetricsConfig().model_dump(mode="json", exclude_none=True):
                del data["metrics"]
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def config_hash(config: Config) -> str:
    """SHA-256 of the resolved config (labels and sweep definitions excluded).

    Parameters
    ----------
    config : Config
        A validated config; its resolved form is hashed.

    Returns
    -------
    str
        64 hex digits. Fields of sections 11-14 written out with the value that means the
        paper's model (``gravity = [0, 0]``, ``kinematics = "linear"``, the default validity
        limits) hash as if they were left out.
    """
    return hashlib.sha256(_canonical(config.resolved()).encode()).hexdigest()


def run_id(config: Config) -> str:
    """Content hash of the resolved config plus flexrun's model version (16 hex digits)."""
    return _run_id(config_hash(config))


def legacy_run_id(config: Config) -> str:
    """The run id this config had before written-out defaults hashed as left out.

    A result stored then under that id is still whole (``flexrun.io.validity``); it is
    another run for the store, which computes the config anew under :func:`run_id`.

    Parameters
    ----------
    config : Config
        The config a stored result holds.

    Returns
    -------
    str
        16 hex digits; equal to ``run_id(config)`` unless the config writes out such a
        default.
    """
    digest = hashlib.sha256(_canonical(config.resolved(), legacy=True).encode()).hexdigest()
    return _run_id(digest)


def _run_id(digest: str) -> str:
    return hashlib.sha256(f"{MODEL_VERSION}:{digest}".encode()).hexdigest()[:16]


def to_toml(config: Config) -> str:
    """The resolved config as TOML text."""
    import tomli_w

    return tomli_w.dumps(config.resolved())
