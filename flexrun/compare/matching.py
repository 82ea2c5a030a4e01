"""Which results are compared with which: files, directories and sweep manifests.

A file is compared with a file. Directories and sweep manifests are compared run by run:
each baseline run is matched, in this order, by run id, by config hash and by its
parameters (the config without ``name``, ``sweep`` and ``solver``); a key that is not
unique on either side does not match. A baseline run without a match is ``missing``, new
runs without a baseline are ``extra``. A run both sets hold as the very same file (two
sweeps of one store sharing their points) passes without being read (:data:`SAME_FILE`),
when its store's index knows it whole and unchanged.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from flexrun.compare.core import compare_results
from flexrun.compare.outcome import Comparison, RunComparison
from flexrun.compare.tolerance import DEFAULT_ATOL, DEFAULT_RTOL, ToleranceTable, as_tolerance
from flexrun.errors import StoreError
from flexrun.io.hdf5 import ResultFile, read_attrs
from flexrun.io.index import whole_entries
from flexrun.io.manifest import Manifest
from flexrun.io.store import result_files
from flexrun.util.tomlvalues import parse_stored_config

__all__ = ["compare_paths", "run_files", "manifest_files", "SAME_FILE"]

#: The note of a run that both sets hold as the same file (one inode, unchanged since its
#: store's index found it whole): a pass, no dataset read.
SAME_FILE = "the same file in both sets (one inode, unchanged): identical, no dataset read"


def manifest_files(path: str | Path) -> list[Path]:
    """The result files of a sweep manifest (``STORE/sweeps/<sweep_id>.json``) that exist.

    Raises
    ------
    StoreError
        The manifest cannot be read.
    """
    _, files = Manifest.read(path)
    return [f for f in files if f.exists()]


def run_files(target: str | Path) -> list[Path] | None:
    """Result files of a directory or a sweep manifest (``.json``); None for a single file."""
    target = Path(target)
    if target.is_dir():
        return result_files(target)
    if target.suffix.lower() == ".json":
        return manifest_files(target)
    return None


class _Identity(dict):
    """Run id, config hash, label of a result file, and its parameter key (the config
    without ``name``, ``sweep`` and ``solver``), parsed from the stored config only when a
    match asks for it (most runs match by run id)."""

    def __init__(self, path: Path, attrs: Mapping[str, Any]):
        super().__init__(run_id=str(attrs.get("run_id", path.stem)),
                         config_hash=str(attrs.get("config_hash", "")),
                         label=str(attrs.get("label", "")))
        self._path, self._toml = path, attrs.get("config_toml", "")

    def __missing__(self, key: str) -> str:
        if key != "parameters":
            raise KeyError(key)
        value = ""
        try:
            cfg = parse_stored_config(self._toml, where=str(self._path))
            params = {k: v for k, v in cfg.items() if k not in ("name", "sweep", "solver")}
            value = json.dumps(params, sort_keys=True)
        except Exception:  # noqa: BLE001 - unreadable config: cannot match by parameters
            pass
        self[key] = value
        return value


def _identity(path: Path, entry=None) -> dict[str, str]:
    """Run id, config hash and a parameter key of a result file, from its attributes only
    (from its index ``entry`` when the store's index knows the file unchanged)."""
    a = entry.attrs if entry is not None else read_attrs(path, validate=False)[0]
    return _Identity(path, a)


def _match(base: list[Path], new: list[Path], indexed: Mapping[Path, Any] | None = None
           ) -> tuple[list[tuple[Path, Path | None, str]], list[Path]]:
    """Pair baseline and new files by run id, then config hash, then parameters
    (``indexed``: index entries of files whose attributes need not be read)."""
    indexed = indexed or {}
    ib = {p: _identity(p, indexed.get(p)) for p in base}
    inew = {p: _identity(p, indexed.get(p)) for p in new}
    pairs: dict[Path, tuple[Path, str]] = {}
    free_new = dict.fromkeys(new)   # ordered; removal in O(1)
    for key in ("run_id", "config_hash", "parameters"):
        todo = [p for p in base if p not in pairs]
        if not todo or not free_new:
            break
        by_new: dict[str, list[Path]] = {}
        for p in free_new:
            if inew[p][key]:
                by_new.setdefault(inew[p][key], []).append(p)
        count_b: dict[str, int] = {}
        for p in todo:
            count_b[ib[p][key]] = count_b.get(ib[p][key], 0) + 1
        for p in todo:
            v = ib[p][key]
            cands = by_new.get(v, []) if v else []
            if len(cands) == 1 and count_b[v] == 1:
                pairs[p] = (cands[0], key)
                del free_new[cands[0]]
    out = [(p, pairs[p][0] if p in pairs else None, pairs[p][1] if p in pairs else "")
           for p in base]
    return out, list(free_new)


def _same_file(a: Path, b: Path, indexed: Mapping[Path, Any]) -> bool:
    """Whether ``a`` and ``b`` are one file (same device and inode) that its store's index
    knows whole and unchanged (the entries' identities are those of the file now): its
    comparison with itself is a pass without reading it."""
    ea, eb = indexed.get(a), indexed.get(b)
    if ea is None or eb is None or ea.stamp != eb.stamp or ea.state != "ok":
        return False
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _opened(path: Path, indexed: Mapping[Path, Any]):
    """``path`` as a ResultFile from its index entry when it has one, else the path (read
    and checked whole by :func:`compare_results`)."""
    entry = indexed.get(path)
    return path if entry is None else ResultFile.from_entry(path, entry)


def compare_paths(baseline: str | Path, new: str | Path, rtol: float = DEFAULT_RTOL,
                  atol: float = DEFAULT_ATOL,
                  tolerances: Mapping[str, Any] | Sequence[tuple[str, Any]] = (),
                  window: tuple[float, float] | None = None, norm: str = "max",
                  ) -> Comparison:
    """Compare two result files, or two sets of runs (directories, sweep manifests).

    Directory runs are matched by run id, then config hash, then by their parameters
    (the config without name, sweep and solver sections, so a baseline can be matched by
    a run with other solver settings). A baseline run without a match is ``missing``
    (a failure); new runs without a baseline are listed in ``extra``.

    Raises
    ------
    StoreError
        A path that does not exist or is not a result; a file compared with a set of runs.
    """
    baseline, new = Path(baseline), Path(new)
    for p in (baseline, new):
        if not p.exists():
            raise StoreError(f"{p}: no such file or directory")
    settings = {"rtol": rtol, "atol": atol, "norm": norm,
                "window": list(window) if window else None,
                "tolerances": {p: [as_tolerance(t).rtol, as_tolerance(t).atol] for p, t in (
                    tolerances.items() if isinstance(tolerances, Mapping) else tolerances)}}
    table = ToleranceTable(rtol, atol, tolerances)
    base_files, new_files = run_files(baseline), run_files(new)
    if (base_files is None) != (new_files is None):
        def kind(files):
            return "file" if files is None else "set of runs"
        raise StoreError(f"cannot compare a {kind(base_files)} ({baseline}) with a "
                         f"{kind(new_files)} ({new})")
    if base_files is None or new_files is None:
        rc = compare_results(baseline, new, tolerances=table, window=window, norm=norm)
        return Comparison(baseline, new, [rc], settings=settings)
    if not base_files:
        raise StoreError(f"{baseline}: no result files (*.h5)")
    # files the stores' indexes know whole and unchanged: attributes from the index, the
    # datasets read without the whole-file check again
    indexed = whole_entries([*base_files, *new_files])
    pairs, extra = _match(base_files, new_files, indexed)
    runs = []
    for pb, pn, how in pairs:
        if pn is None:
            ident = _identity(pb, indexed.get(pb))
            runs.append(RunComparison(pb, None, run_id=ident["run_id"], label=ident["label"],
                                      status="missing",
                                      reasons=[f"no run in {new} matches {pb.name}"],
                                      matched_by=""))
            continue
        if _same_file(pb, pn, indexed):   # a sweep of the same runs: nothing to read
            ident = _identity(pb, indexed[pb])
            rc = RunComparison(pb, pn, run_id=ident["run_id"], label=ident["label"],
                               notes=[SAME_FILE])
            rc.matched_by = how
            runs.append(rc)
            continue
        try:
            rc = compare_results(_opened(pb, indexed), _opened(pn, indexed),
                                 tolerances=table, window=window, norm=norm)
        except StoreError as exc:  # one damaged file is one incomparable run, not the end
            rc = RunComparison(pb, pn, run_id=pb.stem, status="incomparable",
                               reasons=[str(exc)])
        rc.matched_by = how
        runs.append(rc)
    return Comparison(baseline, new, runs, extra=extra, settings=settings)

