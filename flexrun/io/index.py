"""The store's index: what each result file was found to hold, by the file's identity.

``STORE/.index.sqlite`` keeps, per result file, its identity (size, ``st_mtime_ns`` and
inode: a file is only ever replaced by an atomic rename, which makes a new inode) with
what :func:`~flexrun.io.validity.inspect_result` found in it (``ok``, ``failed`` or
``invalid``, the reason, the metrics) and the file's row of the run table
(:meth:`flexrun.io.store.Store.runs`); and per sweep, what the run table needs of its
manifest (the points' run ids, swept values and statuses as columns), by the manifest
file's identity. The index is a cache, never trusted over a file:
an entry counts only while the file on disk has the identity it was made for; anything
else (a new, replaced, touched or removed file, an index that is missing, damaged or of
another version) is read from the file again and the entry rewritten. ``runs verify``
reads every file whatever the index says.

So a re-run of a sweep whose points are all stored, ``runs ls`` and ``report`` stat the
files and read one table instead of opening every file. A sweep's workers send each new
result's entry to the driver with the outcome (it is made from what was just written,
:func:`entry_for_result`), and the driver adds them in batches (:meth:`Index.put`).

The index is SQLite in WAL mode, written without fsync (losing it costs a re-read, not a
wrong answer); several processes may use one store at once.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.util.dotted import flatten
from flexrun.util.jsonsafe import json_safe
from flexrun.util.tomlvalues import parse_stored_config, too_deep

__all__ = ["Entry", "Index", "INDEX_NAME", "stamp_of", "row_from_attrs", "entry_for_result",
           "entry_from_verdict", "stored_metric", "whole_entries", "keep_configs"]

#: The index file in a store.
INDEX_NAME = ".index.sqlite"
#: Bumped when what an entry holds changes: an index of another version is rebuilt.
INDEX_VERSION = 3
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS files (
    name TEXT PRIMARY KEY, size INTEGER, mtime_ns INTEGER, inode INTEGER,
    state TEXT, reason TEXT, metrics TEXT, row TEXT, attrs TEXT, config TEXT);
CREATE TABLE IF NOT EXISTS sweeps (
    sweep_id TEXT PRIMARY KEY, size INTEGER, mtime_ns INTEGER, inode INTEGER, points TEXT);
CREATE TABLE IF NOT EXISTS tables (sweep_id TEXT PRIMARY KEY, key TEXT, data TEXT);
"""


#: An entry's JSON text that does not parse (:func:`_decode_column`).
_BAD = object()


def _decode_column(texts: list[str | None]) -> list[Any]:
    """The JSON texts of one column of entries decoded, in one ``json.loads`` of an array
    when they all parse (``None`` for a missing text; :data:`_BAD` for a damaged one)."""
    present = [t for t in texts if t]
    if not present:
        return [None] * len(texts)
    try:
        values = json.loads("[" + ",".join(present) + "]")
        if len(values) == len(present):   # else a damaged text held a comma
            it = iter(values)
            return [next(it) if t else None for t in texts]
    except (ValueError, RecursionError):
        pass
    out = []
    for t in texts:   # one at a time: only the damaged ones are left out
        try:
            out.append(json.loads(t) if t else None)
        except (ValueError, RecursionError):
            out.append(_BAD)
    return out


def _regular_or_absent(path: Path) -> bool:
    """Whether the index and its WAL files are regular files or not there (a FIFO would
    block the reader that opens it)."""
    import stat

    for suffix in ("", "-wal", "-shm"):
        try:
            mode = os.stat(f"{path}{suffix}").st_mode
        except OSError:
            continue
        if not stat.S_ISREG(mode):
            return False
    return True


def stamp_of(path: str | Path) -> tuple[int, int, int] | None:
    """A file's identity: (size, st_mtime_ns, inode), or ``None`` if it is not there."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ino)


@dataclass
class Entry:
    """What the index holds for one result file.

    Attributes
    ----------
    name : str
        The file name in the store (``<run_id>.h5``).
    stamp : tuple of int
        (size, st_mtime_ns, inode) of the file the entry was made for.
    state : str
        ``"ok"``, ``"failed"`` or ``"invalid"`` (as :class:`~flexrun.io.validity.Verdict`).
    reason : str or None
        The stored error of a failed run, or why a file is invalid.
    metrics : dict
        The stored metrics (JSON-safe).
    row : dict or None
        The file's row of the run table (``None`` for an invalid file).
    attrs : dict or None
        The file's root attributes (JSON-safe; ``None`` for an invalid file, or when not
        asked for, :meth:`Index.get`): what a report needs of a run without opening it.
    config : dict or None
        The stored config parsed (``config_toml``; ``None`` for an invalid
        file, an entry made before the index kept it, or when not asked for): a report
        of 10,000 runs parses no TOML.
    """

    name: str
    stamp: tuple[int, int, int]
    state: str
    reason: str | None = None
    metrics: dict = field(default_factory=dict)
    row: dict | None = None
    attrs: dict | None = None
    config: dict | None = None


def _decoded(v: Any) -> Any:
    """An attribute value as :func:`~flexrun.io.validity.decode_attr` reads it back."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bool):
        return v
    return v


def stored_metric(v: Any) -> Any:
    """A metric value as the writer stores it as an attribute of ``/metrics``: arrays as
    float arrays, booleans as 0/1, None as ``"none"``."""
    if isinstance(v, np.ndarray | list | tuple):
        return np.asarray(v, dtype=float)
    if isinstance(v, bool | np.bool_):
        return int(v)
    if v is None:
        return "none"
    return v


def entry_from_verdict(path: Path, stamp: tuple[int, int, int], verdict) -> Entry:
    """The entry of a file that :func:`~flexrun.io.validity.inspect_result` read (its
    ``stamp`` taken before the read)."""
    if verdict.whole:
        cfg = _stored_config(verdict.attrs, path.name)
        return Entry(path.name, stamp, verdict.state, verdict.reason,
                     json_safe(verdict.metrics),
                     row_from_attrs(verdict.attrs, verdict.metrics, path.name, cfg),
                     json_safe(verdict.attrs), _config_of(cfg))
    return Entry(path.name, stamp, "invalid", verdict.reason)


def _stored_config(attrs: Mapping[str, Any], name: str) -> dict | None:
    """The stored config of a file's root attributes parsed (None when it is not TOML)."""
    try:
        return parse_stored_config(attrs.get("config_toml", ""), where=name)
    except OSError:   # StoreError: a stored config that is not TOML
        return None


def _config_of(cfg: dict | None) -> dict | None:
    """The parsed config as an entry keeps it: as it is when JSON holds it exactly
    (non-finite numbers as JSON's NaN and Infinity); None otherwise (a TOML date: the
    reader parses the file's config)."""
    if cfg is None:
        return None
    try:
        json.dumps(cfg, allow_nan=True)
    except (TypeError, ValueError, RecursionError):
        return None
    return cfg


def row_from_attrs(attrs: Mapping[str, Any], metrics: Mapping[str, Any], name: str,
                   config: dict | None = ...) -> dict[str, Any]:
    """The run-table row of a whole result file from its root and ``/metrics`` attributes.

    Columns: ``run_id``, ``status``, ``error`` (first line), ``label``, ``created_utc``,
    ``wall_time_s``, ``file``, every stored config field flattened (``payload.mass``), every
    metric (per-link arrays as ``name.0``, ``name.1``; a metric whose name is a config
    field as ``metrics.<name>``). ``config``: the stored config already parsed (None when
    it is not TOML; parsed here when not given).
    """
    error = str(attrs.get("error") or "")
    row: dict[str, Any] = {
        "run_id": attrs["run_id"], "status": attrs.get("status", "?"),
        "error": error.strip().splitlines()[0] if error.strip() else None,
        "label": attrs.get("label"), "created_utc": attrs.get("created_utc"),
        "wall_time_s": attrs.get("wall_time_s"), "file": name,
    }
    cfg = _stored_config(attrs, name) if config is ... else config
    cfg = {k: v for k, v in (cfg or {}).items() if k not in ("sweep", "name")}
    for k, v in flatten(cfg).items():
        row.setdefault(k, v)
    for k, v in metrics.items():
        for fk, fv in flatten({k: json_safe(v)}).items():
            row[fk if fk not in row else f"metrics.{fk}"] = fv
    return json_safe(row)


def entry_for_result(path: str | Path, attrs: Mapping[str, Any], metrics: Mapping[str, Any],
                     config: dict | None = None) -> Entry | None:
    """The entry of a result file just written from ``attrs`` and ``metrics`` (the root
    and ``/metrics`` attributes as given to the writer), without reading it back.

    Values are converted as reading them back converts them (numpy scalars to Python,
    metrics as the writer stores them), so the entry equals the one made from the file
    (``tests/io/test_index.py`` compares them). ``None`` when the file is not there.
    ``config``: what parsing ``attrs["config_toml"]`` gives, when the writer knows it
    (:func:`flexrun.util.tomlvalues.dumps_parsed`); else the text is parsed.
    """
    path = Path(path)
    stamp = stamp_of(path)
    if stamp is None:
        return None
    plain = {k: _decoded(v) for k, v in attrs.items()}
    stored = {k: _decoded(stored_metric(v)) for k, v in metrics.items()}
    status = plain.get("status") or "ok"
    reason = (plain.get("error") or "failed") if status == "failed" else None
    if config is None:
        cfg = _stored_config(plain, path.name)
    else:   # as parse_stored_config would give it
        cfg = None if too_deep(config) else config
    return Entry(path.name, stamp, status, reason, json_safe(stored),
                 row_from_attrs(plain, stored, path.name, cfg), json_safe(plain),
                 _config_of(cfg))


class Index:
    """The index of a store directory (see the module docstring).

    Parameters
    ----------
    root : path
        The store directory. Nothing is created until an entry is written.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.path = self.root / INDEX_NAME
        self._db: sqlite3.Connection | None = None
        self._broken = False

    # ------------------------------------------------------------------ connection
    def _connect(self, create: bool, retry: bool = True) -> sqlite3.Connection | None:
        if self._db is not None or self._broken:
            return self._db
        if not create and not self.path.exists():
            return None
        if not _regular_or_absent(self.path):
            self._broken = True   # a FIFO or a directory in its place: never opened
            return None
        db = None
        try:
            db = sqlite3.connect(self.path, timeout=30, isolation_level=None,
                                 check_same_thread=False)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=OFF")
            db.executescript(_SCHEMA)
            columns = [r[1] for r in db.execute("PRAGMA table_info(files)")]
            if "config" not in columns:   # an index of before the configs were kept
                db.execute("ALTER TABLE files ADD COLUMN config TEXT")
            got = db.execute("SELECT value FROM meta WHERE key='version'").fetchone()
            if got is None or got[0] != str(INDEX_VERSION):
                db.execute("BEGIN IMMEDIATE")
                db.execute("DROP TABLE IF EXISTS files")   # another version's columns
                db.execute(_SCHEMA.split(";")[1])
                db.execute("INSERT OR REPLACE INTO meta VALUES ('version', ?)",
                           (str(INDEX_VERSION),))
                db.execute("COMMIT")
        except (sqlite3.Error, OSError):
            with contextlib.suppress(Exception):
                db.close()
            if retry and self.path.exists() and self._remove_file():
                return self._connect(create, retry=False)   # a damaged index: made anew
            self._broken = True   # a read-only store, say: no index, every file is read
            return None
        self._db = db
        return db

    def _remove_file(self) -> bool:
        """Remove a damaged index file (it is a cache); False if it cannot be removed."""
        try:
            for suffix in ("", "-wal", "-shm"):
                Path(f"{self.path}{suffix}").unlink(missing_ok=True)
        except OSError:
            return False
        return True

    def close(self) -> None:
        if self._db is not None:
            with contextlib.suppress(sqlite3.Error):
                self._db.close()
            self._db = None

    # ------------------------------------------------------------------ reading, writing
    def get(self, names: Iterable[str], rows: bool = True, metrics: bool = True,
            attrs: bool = False, stamps: Mapping[str, tuple] | None = None,
            config: bool = False) -> dict[str, Entry]:
        """The entries of these file names that the index holds; ``rows`` / ``metrics``
        False leave those out (``None`` / empty: decoding them is most of the cost for a
        whole store), and the root attributes and the parsed config only with ``attrs``
        and ``config``. With ``stamps`` (name ->
        the file's identity now) only the entries made for those identities (else: not
        checked against the files, :meth:`fresh` does that).

        The JSON of all entries is decoded in one call (a 10,000-run store: one parse of
        one array, not 10,000); an entry whose text is damaged is left out (its file is
        read again)."""
        names = list(names)
        if not names:
            return {}
        db = self._connect(create=False)
        if db is None:
            return {}
        # only the columns asked for: a row and the attributes are kilobytes of text each
        cols = ", ".join(["name, size, mtime_ns, inode, state, reason",
                          "metrics" if metrics else "NULL", "row" if rows else "NULL",
                          "attrs" if attrs else "NULL", "config" if config else "NULL"])
        try:
            if len(names) > 500:   # a whole store: one scan is cheaper than many lookups
                wanted = set(names)
                found = [r for r in db.execute(f"SELECT {cols} FROM files") if r[0] in wanted]
            else:
                marks = ",".join("?" * len(names))
                found = db.execute(f"SELECT {cols} FROM files WHERE name IN ({marks})",
                                   names).fetchall()
        except sqlite3.Error:
            return {}
        if stamps is not None:
            found = [r for r in found if stamps.get(r[0]) == (r[1], r[2], r[3])]
        decoded = [_decode_column([r[k] for r in found]) for k in (6, 7, 8, 9)]
        out: dict[str, Entry] = {}
        for (name, size, mtime, inode, state, reason, *_), m, row, a, c in zip(
                found, *decoded, strict=True):
            if m is _BAD or row is _BAD or a is _BAD:
                continue
            out[name] = Entry(name, (size, mtime, inode), state, reason, m or {},
                              row if rows else None, a if attrs else None,
                              c if isinstance(c, dict) else None)
        return out

    def fresh(self, paths: Iterable[str | Path], rows: bool = True, metrics: bool = True,
              attrs: bool = False, config: bool = False
              ) -> tuple[dict[str, Entry], dict[str, tuple]]:
        """The entries that still describe the files on disk, and the stamps of the files
        that are there (by name); a file without a fresh entry must be read. ``rows``,
        ``metrics`` and ``attrs`` as :meth:`get`."""
        stamps = {}
        for p in paths:
            s = stamp_of(p)
            if s is not None:
                stamps[os.path.basename(p)] = s
        held = self.get(stamps, rows=rows, metrics=metrics, attrs=attrs, stamps=stamps,
                        config=config)
        return held, stamps

    def put(self, entries: Iterable[Entry]) -> None:
        """Add or replace entries (one transaction). A store that cannot be written keeps
        no index: nothing fails."""
        rows = [(e.name, *e.stamp, e.state, e.reason,
                 json.dumps(json_safe(e.metrics), allow_nan=True),
                 None if e.row is None else json.dumps(e.row, allow_nan=True),
                 None if e.attrs is None else json.dumps(e.attrs, allow_nan=True),
                 None if e.config is None else json.dumps(e.config, allow_nan=True))
                for e in entries if e is not None]
        if not rows:
            return
        db = self._connect(create=True)
        if db is None:
            return
        try:
            db.execute("BEGIN IMMEDIATE")
            db.executemany("INSERT OR REPLACE INTO files (name, size, mtime_ns, inode, state, "
                           "reason, metrics, row, attrs, config) VALUES (?,?,?,?,?,?,?,?,?,?)",
                           rows)
            db.execute("COMMIT")
        except sqlite3.Error:
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")

    def put_configs(self, configs: Iterable[tuple[str, tuple[int, int, int], dict]]) -> None:
        """Keep the parsed configs ``(name, stamp, config)`` of entries made before the
        index kept them, for the files of those identities only."""
        rows = [(json.dumps(json_safe(c), allow_nan=True), n, *st) for n, st, c in configs]
        db = self._connect(create=False) if rows else None
        if db is None:
            return
        with contextlib.suppress(sqlite3.Error, ValueError, TypeError):
            db.executemany("UPDATE files SET config = ? WHERE name = ? AND size = ? AND "
                           "mtime_ns = ? AND inode = ?", rows)

    def put_sweep(self, sweep_id: str, stamp: tuple[int, int, int] | None,
                  points: Mapping[str, Any]) -> None:
        """Keep what a run table needs of a sweep's manifest (``points``: its swept keys
        and, per point, the index, run id, swept values, status and error, as columns)
        for the manifest file of identity ``stamp`` (:meth:`sweep_points`)."""
        if stamp is None:
            return
        db = self._connect(create=True)
        if db is None:
            return
        with contextlib.suppress(sqlite3.Error, ValueError, TypeError):
            db.execute("INSERT OR REPLACE INTO sweeps VALUES (?,?,?,?,?)",
                       (sweep_id, *stamp, json.dumps(json_safe(points), allow_nan=True)))

    def sweep_points(self, sweep_id: str, stamp: tuple[int, int, int] | None
                     ) -> dict[str, Any] | None:
        """What :meth:`put_sweep` kept for the manifest of ``sweep_id``, if it was kept for
        the manifest file of identity ``stamp`` (the file now); else None (the manifest
        must be read)."""
        text = self._sweep_text(sweep_id, stamp)
        if text is None:
            return None
        try:
            points = json.loads(text)
        except (ValueError, RecursionError):
            return None
        return points if isinstance(points, dict) else None

    def _sweep_text(self, sweep_id: str, stamp: tuple[int, int, int] | None) -> str | None:
        """The JSON text :meth:`put_sweep` kept for the manifest of ``sweep_id`` if it was
        kept for the manifest file of identity ``stamp``; else None."""
        db = self._connect(create=False)
        if db is None or stamp is None:
            return None
        try:
            got = db.execute("SELECT size, mtime_ns, inode, points FROM sweeps WHERE "
                             "sweep_id = ?", (sweep_id,)).fetchone()
        except sqlite3.Error:
            return None
        if got is None or tuple(got[:3]) != tuple(stamp) or not isinstance(got[3], str):
            return None
        return got[3]

    def put_table(self, sweep_id: str, key: str, data: Mapping[str, Any]) -> None:
        """Keep a sweep's whole run table (``data``: JSON, see
        :meth:`flexrun.io.store.Store.runs`) for the store state ``key`` (a digest of every
        result file's identity, the manifest's and the store's place): the next listing
        of an unchanged store decodes one text instead of a row per run."""
        db = self._connect(create=True)
        if db is None:
            return
        with contextlib.suppress(sqlite3.Error, ValueError, TypeError):
            db.execute("INSERT OR REPLACE INTO tables VALUES (?,?,?)",
                       (sweep_id, key, json.dumps(data, allow_nan=True)))

    def table(self, sweep_id: str, keys: Iterable[str | None]) -> dict[str, Any] | None:
        """What :meth:`put_table` kept for ``sweep_id`` if it was kept for one of the
        states ``keys``."""
        db = self._connect(create=False)
        if db is None:
            return None
        try:
            got = db.execute("SELECT key, data FROM tables WHERE sweep_id = ?",
                             (sweep_id,)).fetchone()
            if got is None or got[0] not in {k for k in keys if k}:
                return None
            data = json.loads(got[1])
        except (sqlite3.Error, ValueError, RecursionError):
            return None
        return data if isinstance(data, dict) else None

    def sweep_points_digest(self, sweep_id: str, stamp: tuple[int, int, int] | None
                            ) -> str | None:
        """A digest of what :meth:`put_sweep` kept for the manifest of identity ``stamp``
        (None when nothing is kept for that manifest file)."""
        text = self._sweep_text(sweep_id, stamp)
        if text is None:
            return None
        import hashlib

        return hashlib.sha256(text.encode()).hexdigest()

    def forget(self, names: Iterable[str]) -> None:
        """Drop the entries of these file names (removed files)."""
        names = list(names)
        db = self._connect(create=False)
        if db is None or not names:
            return
        with contextlib.suppress(sqlite3.Error):
            db.executemany("DELETE FROM files WHERE name = ?", [(n,) for n in names])

    def prune(self, present: Iterable[str]) -> None:
        """Drop the entries of files that are no longer in the store."""
        db = self._connect(create=False)
        if db is None:
            return
        keep = set(present)
        try:
            gone = [n for (n,) in db.execute("SELECT name FROM files") if n not in keep]
        except sqlite3.Error:
            return
        if gone:
            self.forget(gone)


def keep_configs(runs: Iterable[tuple[Path, Entry, dict]]) -> None:
    """Add the configs parsed from the files of ``(path, entry, config)`` to their stores'
    indexes (:meth:`Index.put_configs`; entries made before the index kept configs)."""
    by_dir: dict[Path, list] = {}
    for path, entry, cfg in runs:
        by_dir.setdefault(Path(path).parent, []).append((entry.name, entry.stamp, cfg))
    for folder, items in by_dir.items():
        index = Index(folder)
        index.put_configs(items)
        index.close()


def whole_entries(files: Iterable[Path], config: bool = False) -> dict[Path, Entry]:
    """The result files among ``files`` that their store's index (the index of the folder
    each is in) found whole (``ok`` or ``failed``) and that are unchanged since, with their
    entries and root attributes: a reader may take their attributes and metrics from the
    entry and read their datasets without the whole-file check again
    (:meth:`flexrun.io.hdf5.ResultFile.from_entry`); with ``config``, their parsed
    configs too. Files of a folder without an index are not among them (nothing is
    created)."""
    by_dir: dict[Path, dict[Path, None]] = {}
    for p in files:
        p = Path(p)
        by_dir.setdefault(p.parent, {})[p] = None   # each file once (two sweeps share them)
    out: dict[Path, Entry] = {}
    for folder, unique in by_dir.items():
        paths = list(unique)
        index = Index(folder)
        held, _ = index.fresh(paths, rows=False, attrs=True, config=config)
        index.close()
        for p in paths:
            entry = held.get(p.name)
            if entry is not None and entry.attrs is not None and entry.state in ("ok",
                                                                               "failed"):
                out[p] = entry
    return out
