"""Sweep manifests: the record of one sweep in a result store (``sweeps/<sweep_id>.json``).

A manifest holds what must stay unchanged for a sweep to be resumed (its definition, the
flattened base config, the model version), the command that runs it, and one entry per
point (parameters, run id, the point's config against the base, status, first error line,
metrics, wall time). It is JSON, strict (non-finite numbers as ``null``) and versioned
(:data:`MANIFEST_VERSION`); :class:`flexrun.io.store.Store` reads and writes it under a file
lock.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from flexrun.errors import StoreError
from flexrun.io.atomic import atomic_write_text
from flexrun.util.jsonsafe import json_safe
from flexrun.util.timestamps import utc_timestamp

__all__ = ["Manifest", "MANIFEST_VERSION"]

_RUN_ID = re.compile(r"[0-9a-f]{16}")

#: Version of the manifest format; a manifest of another version is not read.
MANIFEST_VERSION = 1


@dataclass
class Manifest:
    """The record of one sweep in the store (``sweeps/<sweep_id>.json``).

    Attributes
    ----------
    sweep_id : str
    source : str
        The config file the sweep came from.
    identity : dict
        ``definition`` (method, params, ...), ``base`` (the flattened base config) and
        ``model_version``: what must be unchanged to resume the sweep.
    command : str
        The command line that (re)runs the sweep.
    points : list of dict
        Per point: ``index``, ``params``, ``run_id``, ``delta`` (the point's config against
        the base, flattened), ``status`` (``pending``, ``ok``, ``failed``), ``error`` (first
        line), ``metrics``, ``wall_time_s``, ``computed`` (false when found done).
    """

    sweep_id: str
    source: str
    identity: dict
    command: str = ""
    points: list[dict] = field(default_factory=list)
    created_utc: str = field(default_factory=utc_timestamp)
    updated_utc: str = field(default_factory=utc_timestamp)
    state: str = "pending"
    manifest_version: int = MANIFEST_VERSION

    def counts(self) -> dict[str, int]:
        """Number of points by status (``{"ok": 3, "failed": 1}``)."""
        out: dict[str, int] = {}
        for p in self.points:
            out[p.get("status", "pending")] = out.get(p.get("status", "pending"), 0) + 1
        return out

    def point_flat(self, point: dict) -> dict[str, Any]:
        """The flattened resolved config of a point (base with the point's delta)."""
        flat = dict(self.identity.get("base", {}))
        for k, v in point.get("delta", {}).items():
            if v is None:
                flat.pop(k, None)
            else:
                flat[k] = v
        return flat

    def result_paths(self, root: str | Path) -> list[Path]:
        """Where the points' results belong in the store at ``root`` (``<run_id>.h5``)."""
        return [Path(root) / f"{pt['run_id']}.h5" for pt in self.points]

    def to_json(self) -> str:
        """The manifest as strict JSON (non-finite numbers as ``null``): one line per
        point, the rest indented.

        Written through the json module's C encoder (``indent`` would take the pure-Python
        one: 1 ms a point); :func:`~flexrun.util.jsonsafe.json_safe` only for the parts
        that hold something JSON does not (numpy numbers, NaN)."""
        # fields one level deep (asdict's recursive deep copy was most of a save's cost)
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "points"}
        head = json.dumps(json_safe(data), indent=1, allow_nan=False)
        points = ",\n  ".join(_dumps(p) for p in self.points)
        return f'{head[:-2]},\n "points": [\n  {points}\n ]\n}}' if self.points else (
            f'{head[:-2]},\n "points": []\n}}')

    @classmethod
    def from_json(cls, text: str, where: str) -> Manifest:
        """Parse a manifest; ``where`` names the file in the :class:`StoreError`."""
        try:
            data = json.loads(text)
            if data.get("manifest_version") != MANIFEST_VERSION:
                raise ValueError(f"manifest version {data.get('manifest_version')!r}")
            points = data.get("points", [])
            for i, p in enumerate(points if isinstance(points, list) else [None]):
                rid = p.get("run_id") if isinstance(p, dict) else None
                if not isinstance(rid, str) or not _RUN_ID.fullmatch(rid):
                    raise ValueError(f"point {i} has no valid run_id")  # it names a file
            return cls(**data)
        except RecursionError:
            raise StoreError(f"{where}: not a readable sweep manifest (nested too "
                             "deeply)") from None
        except (ValueError, TypeError, AttributeError) as exc:
            raise StoreError(f"{where}: not a readable sweep manifest ({exc})") from None

    @classmethod
    def load(cls, path: str | Path, missing_ok: bool = False) -> Manifest | None:
        """Read a manifest file.

        Parameters
        ----------
        path : path
            ``STORE/sweeps/<sweep_id>.json``.
        missing_ok : bool
            Return ``None`` when the file does not exist (instead of raising).

        Raises
        ------
        StoreError
            The file cannot be read or is not a manifest of this version.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError as exc:
            if missing_ok:
                return None
            raise StoreError(f"{path}: {exc.strerror or exc}") from None
        except OSError as exc:
            raise StoreError(f"{path}: {exc.strerror or exc}") from None
        return cls.from_json(text, str(path))

    @classmethod
    def read(cls, path: str | Path) -> tuple[Manifest, list[Path]]:
        """Read ``STORE/sweeps/<id>.json``: the manifest and its points' result paths.

        The paths are where the results belong (``STORE/<run_id>.h5``), whether or not
        they exist yet.
        """
        path = Path(path)
        manifest = cls.load(path)
        return manifest, manifest.result_paths(path.parent.parent)

    def write(self, path: str | Path) -> Path:
        """Write the manifest to ``path`` atomically, stamping ``updated_utc``.

        The caller holds the manifest's lock (:meth:`flexrun.io.store.Store.save_manifest`).
        """
        path = Path(path)
        self.updated_utc = utc_timestamp()
        try:
            atomic_write_text(path, self.to_json())
        except OSError as exc:  # the store is the folder above sweeps/
            raise StoreError.cannot_write(path.parent.parent, exc) from None
        return path


#: One strict encoder for every point (``json.dumps(..., allow_nan=False)`` makes a new
#: encoder at each call: most of the cost of a 10,000-point manifest).
_STRICT = json.JSONEncoder(allow_nan=False)


def _dumps(value: Any) -> str:
    """``value`` as strict JSON on one line (through :func:`json_safe` when the C encoder
    refuses it as it is: numpy numbers, NaN)."""
    try:
        return _STRICT.encode(value)
    except (TypeError, ValueError):
        return _STRICT.encode(json_safe(value))
