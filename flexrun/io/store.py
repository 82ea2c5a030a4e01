"""The result store: a directory of result files, sweep manifests and a query index.

Layout (``results/`` by default)::

    results/
      <run_id>.h5            one result file per run (:mod:`flexrun.io.hdf5`), written atomically
      sweeps/<sweep_id>.json manifest of a sweep (:mod:`flexrun.io.manifest`)
      .index.sqlite          what each file holds, by its identity (:mod:`flexrun.io.index`)
      .locks/                file locks (:mod:`flexrun.io.locks`): run-<xx>.lock (256 at most,
                             shared by the run ids starting with xx), one per sweep and per
                             manifest, index.lock, writers.lock (shared by running sweeps,
                             exclusive for ``runs rm`` and ``verify --repair``)
      .damaged/              files ``runs verify --repair`` moved out of the store

Files are only ever replaced by atomic renames, and every read-modify-write is under a file
lock, so several sweeps can write to one store at once. A file in the store that is not a
readable flexrun result is reported (:attr:`Store.problems`) and skipped; only regular files
are ever opened (a FIFO named like a result never blocks a reader), and nothing that writes
or deletes follows a symbolic link inside the store (``.locks``, ``.damaged``, lock files).
What only reads never creates a lock or a file, so a read-only store can be listed, shown
and verified; what must write says in one line that the store is read-only.

The store knows where files go, their locks and the state of each run; what a file holds is
:mod:`flexrun.io.hdf5`'s business, what a manifest holds :mod:`flexrun.io.manifest`'s, and
the ``where`` language :mod:`flexrun.io.query`'s.

Python API::

    from flexrun.io.store import Store
    df = Store("results").runs(sweep="model3_payload", where="payload.mass > 0.1")
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import re
import stat
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexrun.errors import ConfigError, StoreError
from flexrun.io.atomic import atomic_write_text, claim_temporary, fsync_path
from flexrun.io.index import INDEX_VERSION, Index, entry_from_verdict, stamp_of
from flexrun.io.locks import LOCK_DIR, StoreLock, Timeout, is_held, lock_dir, read_only, real_dir
from flexrun.io.manifest import Manifest

if TYPE_CHECKING:
    from flexrun.io.hdf5 import StagedResult

__all__ = ["Store", "RunState", "Problem", "Removal", "load_runs", "open_result",
           "constant_column",
           "result_files", "RUN_LOCK_PREFIX", "check_sweep_id"]

_RUN_FILE = re.compile(r"[0-9a-f]{16}\.h5")
_RUN_ID = re.compile(r"[0-9a-f]{16}")
_RUN_PREFIX = re.compile(r"[0-9a-f]{4,16}")
_OLD_RUN_LOCK = re.compile(r"run-[0-9a-f]{16}\.lock")
#: Hex digits of the run id that name its lock: ``run-<first 2>.lock``. Locks are shared by
#: run ids with the same first two digits (at most 256 lock files in a store) rather than
#: one per run: a flock lock file cannot be deleted safely after use (a process waiting on
#: the unlinked file and one creating a new file would both "hold" the lock), so per-run
#: lock files would pile up forever. Two different runs of one stripe only wait for each
#: other; correctness (each run computed once) is unchanged.
RUN_LOCK_PREFIX = 2
#: Lock files of sweeps and manifests that have no manifest are orphaned for ``runs gc``
#: when older than this [s] (and nobody holds them).
_STALE_LOCK_S = 3600.0
_META = ("run_id", "status", "error", "label", "created_utc", "wall_time_s", "file")
#: The lock every running sweep holds shared and ``runs rm`` / ``verify --repair`` exclusive.
_WRITERS = "writers"
#: Rewritten (under the writers' lock) by every removal; a sweep planned before one refuses.
_REMOVALS = "removals"


def _hdf5():
    """:mod:`flexrun.io.hdf5`, imported on first use: what reads only the index and the
    manifests (``runs ls``, the planner of a stored sweep) loads no HDF5, config or numba
    code (``tests/cli/test_runs_ls_imports.py``)."""
    from flexrun.io import hdf5

    return hdf5


def inspect_result(path, run_id=None):
    """:func:`flexrun.io.validity.inspect_result` (imported on first use, as :func:`_hdf5`):
    the planner's whole-file check of a file the index does not know unchanged."""
    from flexrun.io.validity import inspect_result as inspect

    return inspect(path, run_id)


def _kind(path: Path) -> str | None:
    """``"file"`` for a regular file (links followed), another word for anything else
    (``"directory"``, ``"FIFO"``, ...), None when there is nothing."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return "file"
    return ("directory" if stat.S_ISDIR(mode) else "FIFO" if stat.S_ISFIFO(mode)
            else "socket" if stat.S_ISSOCK(mode) else "device")


def _exists(path: Path) -> bool:
    """``path.exists()`` that is False for a name the system refuses (over 255 bytes)."""
    try:
        return path.exists()
    except OSError:
        return False


def _shown(text: str, n: int = 80) -> str:
    text = re.sub(r"[\x00-\x1f\x7f-\x9f]", "?", str(text))
    return text if len(text) <= n else text[:n - 3] + "..."


@dataclass
class RunState:
    """What the store holds for one run id.

    Attributes
    ----------
    state : str
        ``"ok"``, ``"failed"``, ``"missing"`` or ``"unreadable"``.
    error : str or None
        The stored error (failed runs) or why the file cannot be read.
    metrics : dict
        The stored metrics (JSON-safe).
    """

    state: str
    error: str | None = None
    metrics: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.state == "ok"


@dataclass
class Problem:
    """A file in the store that is skipped: ``path`` and ``reason``."""

    path: Path
    reason: str

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


@dataclass
class Removal:
    """What :meth:`Store.remove` or :meth:`Store.gc` removed (or would remove).

    Attributes
    ----------
    files : list of Path
        Result files.
    manifests_removed, manifests_updated : list of Path
        Manifests deleted; manifests whose points for removed/missing runs became pending.
    tmp, locks : list of Path
        Stale temporary files; orphaned lock files.
    """

    files: list[Path] = field(default_factory=list)
    manifests_removed: list[Path] = field(default_factory=list)
    manifests_updated: list[Path] = field(default_factory=list)
    tmp: list[Path] = field(default_factory=list)
    locks: list[Path] = field(default_factory=list)


#: The one rule for sweep ids (the default id from a file name follows it too): letters,
#: digits, ``_ . -``, not starting with a dot, no ``..``, at most :data:`MAX_SWEEP_ID` long.
SWEEP_ID = re.compile(r"(?!\.)(?!.*\.\.)[\w.-]+")
MAX_SWEEP_ID = 128
_LOCK_NAME = re.compile(r"[\w.-]+")


def check_sweep_id(sweep_id: str) -> str:
    """``sweep_id`` if it is a valid sweep id (a plain file name inside the store).

    Raises
    ------
    ConfigError
        An absolute path, a path separator, ``..``, a control character, or over-long.
    """
    if not isinstance(sweep_id, str) or not SWEEP_ID.fullmatch(sweep_id) or len(
            sweep_id) > MAX_SWEEP_ID:
        shown = re.sub(r"[\x00-\x1f\x7f-\x9f]", "?", str(sweep_id))
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise ConfigError(f"bad sweep id {shown!r}: use letters, digits and _ . - only "
                          f"(no path, no '..', at most {MAX_SWEEP_ID} characters)",
                          source="--sweep-id")
    return sweep_id


class Store:
    """A result store directory.

    Parameters
    ----------
    root : path
        The directory (created on first write).
    """

    def __init__(self, root: str | Path = "results"):
        self.root = Path(root)
        #: Files skipped by the last :meth:`records` / :meth:`runs` call.
        self.problems: list[Problem] = []
        # removal stamp when a sweep's manifest was first read (see sweep_lock)
        self._seen_removals: dict[str, str] = {}
        #: What each file holds, by its identity (a cache; :mod:`flexrun.io.index`).
        self.index = Index(self.root)

    # ------------------------------------------------------------------ paths and locks
    @property
    def sweeps_dir(self) -> Path:
        return self.root / "sweeps"

    def path(self, run_id: str) -> Path:
        """Where the result of ``run_id`` lives."""
        return self.root / f"{run_id}.h5"

    def check_writable(self) -> None:
        """Raise ``cannot write ROOT: Read-only file system`` for a store on a read-only
        mount (before any lock or file is made)."""
        if read_only(self.root):
            raise StoreError.cannot_write(self.root, OSError(errno.EROFS,
                                                             os.strerror(errno.EROFS)))

    def _lock(self, name: str, timeout: float = -1, shared: bool = False) -> StoreLock:
        if not _LOCK_NAME.fullmatch(name):  # every lock is a file directly in .locks
            raise ConfigError(f"bad lock name {name[:40]!r}", source=str(self.root))
        self.check_writable()
        return StoreLock(lock_dir(self.root) / f"{name}.lock", timeout, shared,
                         store=self.root)

    def _held(self, name: str) -> bool:
        """Whether somebody holds lock ``name`` (reading only: nothing is created)."""
        return is_held(self.root / LOCK_DIR / f"{name}.lock")

    def run_lock(self, run_id: str, timeout: float = -1):
        """File lock held while ``run_id`` is being computed and written.

        Shared by the run ids with the same first :data:`RUN_LOCK_PREFIX` hex digits, so the
        store keeps a bounded number of lock files (see :data:`RUN_LOCK_PREFIX`).
        """
        return self._lock(f"run-{run_id[:RUN_LOCK_PREFIX]}", timeout)

    @contextlib.contextmanager
    def sweep_lock(self, sweep_id: str, wait: float = 3.0):
        """Held for the whole of a sweep run; a second process running it is refused.

        Waits up to ``wait`` seconds first: the workers of a runner that was just killed
        still hold the lock for a moment (they exit once they notice).
        """
        lock = self._lock(f"sweep-{check_sweep_id(sweep_id)}", timeout=wait)
        writers = self._lock(_WRITERS, timeout=60, shared=True)
        seen = self._seen_removals.pop(sweep_id, None)
        try:
            lock.acquire()
        except Timeout:
            raise StoreError(f"sweep {sweep_id!r} is being run by another process on store "
                             f"{self.root}") from None
        try:
            try:
                writers.acquire()
            except Timeout:
                raise StoreError(f"{self.root} is being cleaned (runs rm or verify --repair); "
                                 "run the sweep again when that has finished") from None
            try:
                if seen is not None and seen != self._removal_stamp():
                    raise StoreError(f"runs were removed from {self.root} while sweep "
                                     f"{sweep_id!r} was planned; nothing was run: run the "
                                     "command again")
                yield
            finally:
                writers.release()
        finally:
            lock.release()

    @contextlib.contextmanager
    def _excluding_sweeps(self, what: str):
        """Held while runs leave the store (``runs rm``, ``verify --repair``): no sweep runs
        meanwhile (each holds the writers' lock shared), and a sweep planned before refuses
        to start (:meth:`sweep_lock`)."""
        lock = self._lock(_WRITERS, timeout=0)
        try:
            lock.acquire()
        except Timeout:
            running = [s for s in self.sweep_ids() if self.sweep_running(s)]
            raise StoreError(f"a sweep is running on {self.root}"
                             + (f" ({', '.join(running[:3])})" if running else "")
                             + f": {what} would remove what it counts on; nothing was "
                             "changed, run it again when the sweep has finished") from None
        try:
            atomic_write_text(lock_dir(self.root) / f"{_REMOVALS}.stamp", uuid.uuid4().hex)
            yield
        except OSError as exc:
            if isinstance(exc, StoreError):
                raise
            raise StoreError.cannot_write(self.root, exc) from None
        finally:
            lock.release()

    def _removal_stamp(self) -> str:
        p = self.root / LOCK_DIR / f"{_REMOVALS}.stamp"
        if _kind(p) != "file":
            return ""
        try:
            return p.read_text(encoding="utf-8")
        except OSError:
            return ""

    def sweep_running(self, sweep_id: str) -> bool:
        """Whether a process holds the sweep's lock (is running it) right now."""
        return self._held(f"sweep-{check_sweep_id(sweep_id)}")

    # ------------------------------------------------------------------ runs
    def status(self, run_id: str) -> RunState:
        """State of ``run_id`` in the store, by :func:`~flexrun.io.validity.inspect_result`
        (or the index's record of it while the file is unchanged)."""
        return self.statuses([run_id])[run_id]

    def statuses(self, run_ids) -> dict[str, RunState]:
        """:meth:`status` of many runs: the files the index knows unchanged are not read,
        the others are read and added to the index (in one batch; not in a read-only
        store)."""
        run_ids = list(dict.fromkeys(run_ids))
        paths = {rid: self.path(rid) for rid in run_ids}
        held, stamps = self.index.fresh(paths.values(), rows=False)
        out: dict[str, RunState] = {}
        new = []
        for rid, path in paths.items():
            entry = held.get(path.name)
            if entry is None:
                stamp = stamps.get(path.name)
                v = inspect_result(path, rid) if stamp is not None else None
                if v is None or v.state == "missing":
                    out[rid] = RunState("missing")
                    continue
                entry = entry_from_verdict(path, stamp, v)
                new.append(entry)
            if entry.state == "invalid":  # damaged, cut, foreign or crafted: recomputed
                out[rid] = RunState("unreadable", entry.reason)
            else:
                out[rid] = RunState(entry.state, None if entry.state == "ok"
                                    else str(entry.reason), entry.metrics)
        if new and not read_only(self.root):
            self.index.put(new)
        return out

    def write(self, result, with_entry: bool = False):
        """Write a :class:`flexrun.run.simulate.RunResult` as ``<run_id>.h5`` (atomic).

        With ``with_entry``: ``(path, entry)``, the file's index entry made from what was
        written (for the caller to add to :attr:`index`, in batches)."""
        return _hdf5().write_result(result, self.path(result.run_id), with_entry=with_entry)

    def stage(self, result) -> StagedResult:
        """:meth:`write` up to the rename (:func:`flexrun.io.hdf5.stage_result`): for a
        group of files made durable together (:meth:`sync`), each committed under its run
        lock (:meth:`StagedResult.commit`), then :meth:`sync_renames` once."""
        return _hdf5().stage_result(result, self.path(result.run_id))

    def sync(self, staged: list[StagedResult]) -> None:
        """Make staged files durable before they are committed (one flush for all)."""
        _hdf5().sync_results(staged)

    def sync_renames(self) -> None:
        """Make the renames of committed files durable (the store directory's fsync)."""
        _hdf5().sync_directory(self.root)

    def write_failed(self, config, error: str, wall_time_s: float = 0.0) -> Path:
        """Record ``config`` as failed with ``error`` and no data (e.g. after a timeout)."""
        from flexrun.results.record import failed_result  # deferred, as _hdf5

        return self.write(failed_result(config, error, wall_time_s))

    def verify(self) -> list[tuple[Path, Any]]:
        """Check every result file (checksums included) with the planner's check; an entry
        named like a result that is not a regular file (a directory, a FIFO) is bad.

        Returns
        -------
        list of (Path, Verdict)
            One per result file, in name order (see :func:`~flexrun.io.validity.inspect_result`).
        """
        return [(p, inspect_result(p, p.stem)) for p in self._h5_entries()]

    def quarantine(self, paths) -> Path:
        """Move result files out of the store's "done" set into ``STORE/.damaged/``.

        The next sweep recomputes their points (a missing file is a point to run): the
        manifests are set back to ``pending`` for their run ids first (under each manifest's
        lock, metrics and "complete" state dropped), then the files are moved, so a write
        refused half-way (a full disk) leaves no manifest saying ``ok`` for a moved file. A
        name already in ``.damaged`` is kept: the new copy gets ``<name>.1.h5``, ... Not
        while a sweep runs. Returns the folder.

        Raises
        ------
        StoreError
            A read-only or full store, ``.damaged`` a link, a sweep running.
        """
        paths = [Path(p) for p in paths]
        dest = real_dir(self.root / ".damaged", "the quarantine folder")
        ids = {p.stem for p in paths if _RUN_ID.fullmatch(p.stem)}
        with self._excluding_sweeps("runs verify --repair"):
            for sid in self.sweep_ids():
                with contextlib.suppress(ConfigError):  # an unreadable manifest: left as is
                    try:
                        self._forget(sid, lambda pt: pt.get("run_id") in ids)
                    except StoreError as exc:
                        if "cannot write" in str(exc):
                            raise
            dest.mkdir(exist_ok=True)
            real_dir(dest, "the quarantine folder")
            for p in paths:
                lock = (self.run_lock(p.stem, timeout=30) if _RUN_ID.fullmatch(p.stem)
                        else contextlib.nullcontext())
                with lock:
                    os.rename(p, _free_name(dest, p.name))
            fsync_path(dest)
            fsync_path(self.root)
        return dest

    def clean_tmp(self, run_ids=None) -> list[Path]:
        """Remove temporary files left by killed writers: those no live writer holds
        (:func:`flexrun.io.atomic.claim_temporary`).

        Parameters
        ----------
        run_ids : iterable of str, optional
            Only these runs' temporary files (default: all).
        """
        if not self.root.is_dir():
            return []
        wanted = None if run_ids is None else set(run_ids)
        removed = []
        for p in self.root.glob(".*.h5.tmp"):
            rid = p.name[1:].split(".", 1)[0]
            if wanted is not None and rid not in wanted:
                continue
            if claim_temporary(p):
                removed.append(p)
        return removed

    def _scan(self) -> tuple[list[str], list[str]]:
        """The names of the non-hidden ``*.h5`` entries at the top of the store, sorted:
        ``(regular files, anything else)``; one directory read, no ``stat`` of a regular
        file (the directory entry says its type; links are followed)."""
        files, odd = [], []
        try:
            with os.scandir(self.root) as it:
                for e in it:
                    if e.name.endswith(".h5") and not e.name.startswith("."):
                        try:
                            regular = e.is_file()
                        except OSError:
                            regular = False
                        (files if regular else odd).append(e.name)
        except OSError:   # no store yet, or not a directory
            return [], []
        return sorted(files), sorted(odd)

    def _h5_entries(self) -> list[Path]:
        """Every non-hidden ``*.h5`` entry at the top of the store, of any kind."""
        files, odd = self._scan()
        return [self.root / n for n in sorted(files + odd)]

    def result_files(self) -> list[Path]:
        """The ``*.h5`` regular files at the top of the store (hidden temporaries, FIFOs,
        directories excluded: only regular files are ever opened)."""
        return [self.root / n for n in self._scan()[0]]

    def records(self) -> list[dict[str, Any]]:
        """One row (dict) per readable result file; unreadable ones go to :attr:`problems`.

        Rows come from the index for files it knows unchanged (:mod:`flexrun.io.index`);
        the others are read and added to it (not in a read-only store).
        """
        return self._records(*self._stamped())

    def _stamped(self) -> tuple[list[str], list[str], dict[str, tuple]]:
        """:meth:`_scan` and the identity of each regular file (name -> stamp)."""
        names, odd = self._scan()
        root = os.fspath(self.root)
        stamps = {}
        for n in names:
            st = stamp_of(os.path.join(root, n))
            if st is not None:
                stamps[n] = st
        return names, odd, stamps

    def _odd_problems(self, odd: list[str]) -> list[Problem]:
        return [Problem(self.root / n, f"not a regular file (a {_kind(self.root / n)})")
                for n in odd if _kind(self.root / n) is not None]

    def _records(self, names: list[str], odd: list[str], stamps: dict[str, tuple]
                 ) -> list[dict[str, Any]]:
        """:meth:`records` of the files :meth:`_stamped` found."""
        self.problems = self._odd_problems(odd)
        held = self.index.get(stamps, metrics=False, stamps=stamps)   # rows hold metrics
        real_root = os.fspath(self.root.resolve())
        rows, new = [], []
        for name in names:
            entry = held.get(name)
            if entry is None:
                stamp = stamps.get(name)
                if stamp is None:
                    continue
                path = self.root / name
                entry = entry_from_verdict(path, stamp, inspect_result(path))
                new.append(entry)
            if entry.row is None:   # the planner's check: a file it would recompute is no row
                self.problems.append(Problem(self.root / name, str(entry.reason)))
                continue
            # the index keeps the name (a store may move); a row gives a path that opens
            row = entry.row if name in held else dict(entry.row)   # a new entry is put
            row["file"] = os.path.join(real_root, name)
            rows.append(row)
        if not read_only(self.root):
            self.index.put(new)
            self.index.prune(stamps)
        return rows

    def _prefix_hits(self, ident: str) -> list[Path]:
        """Result files (regular files) of the store whose run id starts with ``ident``,
        a run id or a prefix of at least 4 hex digits; anything else (a path) hits nothing."""
        if not _RUN_PREFIX.fullmatch(ident):
            return []
        exact = self.path(ident)
        if _kind(exact) == "file":
            return [exact]
        return [p for p in self.result_files() if p.stem.startswith(ident)]

    def _ambiguous(self, ident: str, hits: list[Path]) -> StoreError:
        return StoreError(f"{ident!r} matches {len(hits)} runs in {self.root}: "
                          + ", ".join(p.stem for p in hits[:5])
                          + (" ..." if len(hits) > 5 else "") + "; give more characters")

    def find(self, ident: str) -> Path:
        """The result file of a run id or a unique prefix of one (>= 4 characters)."""
        hits = self._prefix_hits(ident)
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise self._ambiguous(ident, hits)
        raise StoreError(f"no run or sweep {_shown(ident)!r} in {self.root}")

    def resolve(self, ident: str | Path) -> Path:
        """What a command-line input names: an existing file or directory, else a sweep id
        of the store (its manifest), else a run id or unique prefix (its result file).

        The one resolver of ``info``, ``report``, ``compare``, ``animate`` and ``runs show``.

        Raises
        ------
        StoreError
            Nothing matches, or the prefix matches several runs (or a run and a sweep).
        """
        p = Path(ident)
        if _exists(p):
            return p
        text = str(ident)
        manifest = (self.manifest_path(text) if SWEEP_ID.fullmatch(text)
                    and len(text) <= MAX_SWEEP_ID else None)
        hits = self._prefix_hits(text)
        if manifest is not None and manifest.is_file():
            if hits:
                raise StoreError(f"{text!r} is both a sweep and a run prefix in {self.root}: "
                                 f"give the manifest path {manifest} or more characters")
            return manifest
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise self._ambiguous(text, hits)
        raise StoreError(f"{_shown(text)}: no such file, directory, sweep or run (in store "
                         f"{self.root})")

    # ------------------------------------------------------------------ maintenance
    def select(self, ids=(), sweep: str | None = None, where: str | None = None) -> list[str]:
        """Run ids of the store chosen by id prefixes, a sweep and/or a ``where`` filter.

        Only runs that have a result file are returned (pending points are not runs). An id
        may also be the path of a result file directly in the store; a path anywhere else
        selects nothing.

        Raises
        ------
        ConfigError
            An empty or blank ``where`` (it would select every run).
        StoreError
            A prefix or path that matches nothing or several runs; nothing selected at all.
        """
        if where is not None and not where.strip():
            raise ConfigError("an empty filter would select every run; say which runs "
                              "(e.g. --where 'status == \"failed\"')", source="--where")
        chosen: list[str] = []
        for ident in ids:
            hits = self._prefix_hits(str(ident)) or self._path_hit(str(ident))
            if not hits:
                raise StoreError(f"no run {_shown(ident)!r} in {self.root}")
            if len(hits) > 1:
                raise self._ambiguous(str(ident), hits)
            chosen.append(hits[0].stem)
        if sweep is not None or where is not None or not ids:
            if not ids and sweep is None and where is None:
                raise StoreError("say which runs: run ids, --sweep ID or --where EXPR")
            df = self.runs(sweep=sweep, where=where)
            listed = [r for r, f in zip(df.get("run_id", []), df.get("file", []), strict=True)
                      if isinstance(f, str) and f]
            chosen = listed if not ids else [r for r in chosen if r in set(listed)]
        chosen = list(dict.fromkeys(chosen))
        if not chosen:
            what = " and ".join(x for x in (
                f"sweep {sweep}" if sweep else "", f"--where {where!r}" if where else "") if x)
            raise StoreError(f"no runs in {self.root} match {what or 'the ids'}")
        return chosen

    def _path_hit(self, ident: str) -> list[Path]:
        """``[path]`` when ``ident`` is the path of a result file directly in the store."""
        p = Path(ident)
        if not _RUN_FILE.fullmatch(p.name) or _kind(p) != "file":
            return []
        try:
            inside = p.parent.resolve() == self.root.resolve()
        except OSError:
            return []
        return [self.path(p.stem)] if inside and _kind(self.path(p.stem)) == "file" else []

    def remove(self, run_ids, dry_run: bool = False, drop_manifest: str | None = None
               ) -> Removal:
        """Delete the result files of ``run_ids`` and forget them in every manifest.

        A manifest point whose run was removed goes back to ``pending`` (its status,
        error and metrics dropped), so resuming the sweep recomputes it. Not while a sweep
        runs on the store (it would record them as done): a :class:`StoreError` then, and
        nothing is removed.

        Parameters
        ----------
        run_ids : iterable of str
            Full run ids (:meth:`select`).
        dry_run : bool
            Only say what would go (reads only: works on a read-only store).
        drop_manifest : str, optional
            Also delete this sweep's manifest (``runs rm --sweep ID``).
        """
        ids = {r for r in run_ids if _RUN_ID.fullmatch(str(r))}
        out = Removal(files=[self.path(r) for r in sorted(ids) if _kind(self.path(r)) == "file"])
        if drop_manifest is not None and self.manifest_path(drop_manifest).is_file():
            out.manifests_removed.append(self.manifest_path(drop_manifest))
        for sid in self.sweep_ids():
            if sid == drop_manifest:
                continue
            m = self.load_manifest(sid)
            if m is not None and any(p["run_id"] in ids and p.get("status") != "pending"
                                     for p in m.points):
                out.manifests_updated.append(self.manifest_path(sid))
        if dry_run:
            return out
        with self._excluding_sweeps("runs rm"):
            for path in out.files:
                with self.run_lock(path.stem, timeout=60):
                    path.unlink(missing_ok=True)
            for path in out.manifests_removed:
                with self._lock(f"manifest-{path.stem}", timeout=60):
                    path.unlink(missing_ok=True)
            for path in out.manifests_updated:
                self._forget(path.stem, lambda p: p["run_id"] in ids)
        return out

    def _forget(self, sweep_id: str, gone) -> int:
        """Mark the points of a manifest for which ``gone(point)`` holds as pending (their
        status, error and metrics dropped; a "complete" sweep becomes "incomplete"), under
        the manifest's lock: the one read-modify-write of a manifest outside a sweep."""
        with self._lock(f"manifest-{sweep_id}", timeout=60):
            m = self.load_manifest(sweep_id)
            if m is None:
                return 0
            n = 0
            for p in m.points:
                if p.get("status") != "pending" and gone(p):
                    p.update(status="pending", error=None, computed=False)
                    p.pop("metrics", None)
                    n += 1
            if n:
                if m.state == "complete":
                    m.state = "incomplete"
                m.write(self.manifest_path(sweep_id))
            return n

    def gc(self, dry_run: bool = False, stale_s: float = _STALE_LOCK_S) -> Removal:
        """Clean the store: temporary files no writer holds, orphaned lock files, manifest
        points that point at missing result files.

        - a temporary file (``.*.tmp``: results, manifests, the index) is removed only when
          no live writer holds it (:func:`flexrun.io.atomic.claim_temporary`), whatever
          wrote it: a write in progress keeps its file;
        - a lock file is orphaned when nobody holds it and it is not one of the store's
          current locks: a per-run lock of older flexrun versions (``run-<run_id>.lock``),
          or the lock of a sweep or manifest that has no manifest (and is older than
          ``stale_s``);
        - a manifest point recorded ``ok``/``failed`` whose result file is gone goes back to
          ``pending``, except in the manifest of a sweep running now (it owns it).

        Nothing is followed through a link: a ``.locks`` or ``sweeps`` folder that is one is
        an error, a lock file or temporary that is one is left alone. ``dry_run`` only reads
        (it works on a read-only store).

        Raises
        ------
        StoreError
            A read-only store (without ``dry_run``), a folder that is a link.
        """
        out = Removal()
        if not self.root.is_dir():
            return out
        if not dry_run:
            self.check_writable()
        locks = real_dir(self.root / LOCK_DIR, "the lock folder")
        sweeps_dir = real_dir(self.sweeps_dir, "the sweeps folder")
        now = time.time()

        def old(p: Path) -> bool:
            try:
                return now - os.lstat(p).st_mtime > stale_s
            except OSError:
                return False

        for p in sorted(self.root.glob(".*.tmp")) + sorted(sweeps_dir.glob(".*.tmp")):
            if claim_temporary(p, dry_run=dry_run):
                out.tmp.append(p)
        sweeps = set(self.sweep_ids())
        for p in sorted(locks.glob("*.lock")) if locks.is_dir() else []:
            name = p.name[:-len(".lock")]
            kind, _, sid = name.partition("-")
            orphan = bool(_OLD_RUN_LOCK.fullmatch(p.name)) or (
                kind in ("sweep", "manifest") and sid not in sweeps and old(p))
            if not orphan or not stat.S_ISREG(os.lstat(p).st_mode) or self._held(name):
                continue
            if dry_run:
                out.locks.append(p)
                continue
            try:
                with self._lock(name, timeout=0):  # deleted while held: nobody waits on it
                    p.unlink()
                out.locks.append(p)
            except (Timeout, OSError):
                continue
        for sid in sorted(sweeps):
            if self.sweep_running(sid):
                continue  # a running sweep owns its manifest
            m = self.load_manifest(sid)
            if m is not None and any(p.get("status") in ("ok", "failed")
                                     and _kind(self.path(p["run_id"])) != "file"
                                     for p in m.points):
                out.manifests_updated.append(self.manifest_path(sid))
        if not dry_run:
            for path in out.manifests_updated:
                self._forget(path.stem, lambda pt: _kind(self.path(pt["run_id"])) != "file")
        return out

    # ------------------------------------------------------------------ manifests
    def manifest_path(self, sweep_id: str) -> Path:
        """``sweeps/<sweep_id>.json``, for an id that :func:`check_sweep_id` accepts."""
        return self.sweeps_dir / f"{check_sweep_id(sweep_id)}.json"

    def sweep_ids(self) -> list[str]:
        """Ids of the sweeps whose manifest (a regular file) is in the store."""
        if not self.sweeps_dir.is_dir():
            return []
        return sorted(p.stem for p in self.sweeps_dir.glob("*.json")
                      if not p.name.startswith(".") and SWEEP_ID.fullmatch(p.stem)
                      and len(p.stem) <= MAX_SWEEP_ID and _kind(p) == "file")

    def load_manifest(self, sweep_id: str) -> Manifest | None:
        """The manifest of ``sweep_id``, or ``None`` if there is none.

        Raises
        ------
        StoreError
            The manifest exists but cannot be read.
        """
        path = self.manifest_path(sweep_id)
        self._seen_removals.setdefault(sweep_id, self._removal_stamp())
        kind = _kind(path)
        if kind not in ("file", None):  # a FIFO would block the read
            raise StoreError(f"{path}: not a readable sweep manifest (a {kind})")
        return Manifest.load(path, missing_ok=True)

    def save_manifest(self, manifest: Manifest) -> Path:
        """Write a manifest atomically (under its lock)."""
        path = self.manifest_path(manifest.sweep_id)
        try:
            with self._lock(f"manifest-{manifest.sweep_id}", timeout=60):
                manifest.write(path)
                if manifest.state != "running":   # the last save of a sweep: for runs ls
                    self.index.put_sweep(manifest.sweep_id, stamp_of(path),
                                         _sweep_columns(manifest))
                return path
        except StoreError:
            raise
        except OSError as exc:
            raise StoreError.cannot_write(self.root, exc) from None

    # ------------------------------------------------------------------ queries
    def runs(self, sweep: str | None = None, where: str | None = None):
        """The runs as a pandas DataFrame, one row per run (or per point with ``sweep``).

        Columns: ``run_id``, ``status``, ``error`` (first line), ``label``, ``created_utc``,
        ``wall_time_s``, ``file``; every config field flattened to a dotted name
        (``payload.mass``, ``joints.0.ks``, ``solver.t_end``, ...); every metric (per-link
        arrays as ``name.0``, ``name.1``). With ``sweep``: also ``point`` and the swept keys
        first, and a row for points not run yet (``status`` ``pending``).

        Parameters
        ----------
        sweep : str, optional
            A sweep id of the store.
        where : str, optional
            A filter expression (see :mod:`flexrun.io.query`).

        Raises
        ------
        StoreError
            Unknown sweep id or unreadable manifest.
        ConfigError
            A malformed ``where``.
        """
        import pandas as pd

        if sweep is None:
            df = _frame(self.records())
            if df.empty:
                df = pd.DataFrame(columns=list(_META))
            df = df.sort_values("created_utc", kind="stable").reset_index(drop=True)
        else:
            df = self._sweep_table(sweep)
        if where:
            # deferred: the query parser loads only when runs are filtered (cold start)
            from flexrun.io.query import where as _where

            df = df[_where(df, where).to_numpy()].reset_index(drop=True)
        return df

    def _sweep_table(self, sweep_id: str):
        """The run table of a sweep: kept whole in the index for the store's state (every
        result file's identity, the store's place, the index version, and the manifest's
        identity, or for a sweep whose every point has its file the manifest's columns kept
        in the index, which a re-run writes again the same); made from the rows and the
        manifest when that state changed, and kept again."""
        import pandas as pd

        names, odd, stamps = self._stamped()
        path = self.manifest_path(sweep_id)
        mstamp = stamp_of(path) if _kind(path) == "file" else None
        if mstamp is None:
            return self._sweep_frame(sweep_id, {
                r["run_id"]: r for r in self._records(names, odd, stamps)})
        import hashlib

        state = hashlib.sha256(repr((INDEX_VERSION, os.fspath(self.root.resolve()),
                                     odd)).encode())
        state.update(repr(sorted(stamps.items())).encode())

        def key(*part):
            h = state.copy()
            h.update(repr(part).encode())
            return h.hexdigest()

        by_manifest = key("manifest", mstamp)
        digest = self.index.sweep_points_digest(sweep_id, mstamp)
        kept = self.index.table(sweep_id, (by_manifest, digest and key("points", digest)))
        if kept is not None:
            with contextlib.suppress(KeyError, TypeError, ValueError):
                n = kept["rows"]
                df = pd.DataFrame({c: v if isinstance(v, list) else [v["value"]] * n
                                   for c, v in kept["columns"].items()},
                                  columns=list(kept["columns"]))
                df.attrs["sweep_keys"] = list(kept["keys"])
                self.problems = self._odd_problems(odd) + [
                    Problem(self.root / name, reason) for name, reason in kept["problems"]]
                return df
        records = self._records(names, odd, stamps)
        df = self._sweep_frame(sweep_id, {r["run_id"]: r for r in records})
        if not read_only(self.root) and not self.sweep_running(sweep_id):
            # every point with its file: the table is the kept columns' and the rows'
            complete = not df.empty and not df["status"].isin(["pending", "missing"]).any()
            digest = self.index.sweep_points_digest(sweep_id, mstamp) if complete else None
            odd_paths = {p.path for p in self._odd_problems(odd)}
            self.index.put_table(sweep_id, key("points", digest) if digest else by_manifest, {
                "rows": len(df), "keys": list(df.attrs.get("sweep_keys", [])),
                "columns": {c: _column_json(df[c].tolist()) for c in df.columns},
                "problems": [(p.path.name, p.reason) for p in self.problems
                             if p.path not in odd_paths]})
        return df

    def keep_sweep_table(self, sweep_id: str, computed: int) -> None:
        """At the end of a sweep that computed ``computed`` points: make and keep its run
        table (:meth:`runs`) when that is at least :data:`KEEP_TABLE_POINTS` points, so the
        first ``runs ls --sweep`` after it costs what the later ones cost (about a second
        of CPU for 10,000 runs, here instead of there); smaller ones are quick to list
        either way. Nothing fails: a table that cannot be made is made by the listing."""
        if computed < KEEP_TABLE_POINTS or read_only(self.root):
            return
        with contextlib.suppress(StoreError, ConfigError, OSError, ImportError):
            self._sweep_table(sweep_id)

    def _sweep_frame(self, sweep_id: str, by_id: dict[str, dict]):
        path = self.manifest_path(sweep_id)
        stamp = stamp_of(path) if _kind(path) == "file" else None
        kept = self.index.sweep_points(sweep_id, stamp)
        if kept is not None and all(r in by_id for r in kept["run_id"]):
            # every point has its file: the manifest's columns kept in the index suffice
            keys = list(kept["keys"])
            values = [kept["params"][k] for k in keys]
            rows = [{"point": i, **dict(zip(keys, vs, strict=True)), **by_id[r]}
                    for i, r, *vs in zip(kept["index"], kept["run_id"], *values,
                                         strict=True)]
            df = _frame(rows, ["point", *keys])
            df.attrs["sweep_keys"] = keys
            return df
        m = self.load_manifest(sweep_id)
        if m is None:
            known = ", ".join(self.sweep_ids()) or "none"
            raise StoreError(f"no sweep {sweep_id!r} in {self.root} (sweeps: {known})")
        if stamp is not None and not read_only(self.root):
            self.index.put_sweep(sweep_id, stamp, _sweep_columns(m))
        rows = []
        keys = list(m.identity.get("definition", {}).get("params", {}))
        for p in m.points:
            row = by_id.get(p["run_id"])
            if row is None:
                row = {"run_id": p["run_id"], "status": "pending", **m.point_flat(p)}
                if p.get("status") == "failed":  # recorded but the file is gone
                    row.update(status="missing", error=p.get("error"))
            row = {"point": p["index"], **{k: p["params"].get(k) for k in keys}, **row}
            rows.append(row)
        df = _frame(rows, ["point", *keys])
        df.attrs["sweep_keys"] = keys   # the swept keys, for who lists the sweep
        return df


#: A sweep that computed this many points keeps its run table at its end
#: (:meth:`Store.keep_sweep_table`).
KEEP_TABLE_POINTS = 1000


def constant_column(values: list) -> bool:
    """Whether every value of a column is one plain value of one type with one text.

    Parameters
    ----------
    values : list
        A column (``str``, ``int``, ``bool``, ``float`` or ``None`` values count).

    Returns
    -------
    bool
        True when all are equal with one text (0.0 is not -0.0, every NaN is ``nan``),
        tested in C-speed passes; False for an empty column or other values.
    """
    if not values:
        return False
    first = values[0]
    kind = type(first)
    n = len(values)
    if kind not in (float, str, int, bool, type(None)) or set(map(type, values)) != {kind}:
        return False
    if kind is not float:
        return values.count(first) == n
    if first != first:
        return sum(map(math.isnan, values)) == n
    return values.count(first) == n and (first != 0.0 or len(set(map(repr, values))) == 1)


def _column_json(values: list) -> list | dict:
    """A column of a kept run table: ``{"value": v}`` when every value is the same
    (:func:`constant_column`), else the list."""
    return {"value": values[0]} if constant_column(values) else values


def _sweep_columns(m: Manifest) -> dict[str, Any]:
    """What the run table of a sweep takes from its manifest, as columns: the swept keys,
    and per point its index, run id and swept values (:meth:`Index.put_sweep`)."""
    keys = list(m.identity.get("definition", {}).get("params", {}))
    return {"keys": keys, "index": [p["index"] for p in m.points],
            "run_id": [p["run_id"] for p in m.points],
            "params": {k: [p["params"].get(k) for p in m.points] for k in keys}}


def _frame(rows: list[dict[str, Any]], first: list[str] = ()):
    """The run table of ``rows`` (dicts) as a DataFrame, built column by column (a
    10,000-run table: far faster than from the dicts), the columns in the order of
    :func:`_ordered` (``first``, then the others as they first appear); a key a row lacks
    is NaN there (as ``pandas.DataFrame(rows)`` makes it)."""
    import pandas as pd

    seen: dict[str, None] = {}
    for r in rows:
        seen.update(dict.fromkeys(r))
    cols = _ordered(dict.fromkeys([*(c for c in first if c in seen), *seen]))
    nan = float("nan")
    return pd.DataFrame({c: [r.get(c, nan) for r in rows] for c in cols}, columns=cols)


def _ordered(columns) -> list[str]:
    cols = list(columns)
    front = [c for c in ("point",) if c in cols]
    meta = [c for c in _META if c in cols and c not in front]
    return front + meta + [c for c in cols if c not in front and c not in meta]


def _free_name(folder: Path, name: str) -> Path:
    """``folder/name``, or ``folder/<stem>.<k>.h5`` for the first ``k`` not taken."""
    target = folder / name
    stem, suffix = os.path.splitext(name)
    k = 0
    while os.path.lexists(target):
        k += 1
        target = folder / f"{stem}.{k}{suffix}"
    return target


def result_files(directory: str | Path) -> list[Path]:
    """Every ``*.h5`` regular file under ``directory``, recursively, hidden entries skipped.

    Unlike :meth:`Store.result_files` (the top level of a store), this finds results in any
    directory tree (a copy of a store, a folder of baselines).
    """
    root = Path(directory)
    out = []
    for p in sorted(root.rglob("*.h5")):
        rel = p.relative_to(root).parts
        if not any(part.startswith(".") for part in rel) and _kind(p) == "file":
            out.append(p)  # a FIFO or directory named *.h5 is never opened
    return out


def load_runs(store: str | Path = "results", sweep: str | None = None,
              where: str | None = None):
    """The runs of a store as a table: ``Store(store).runs(sweep, where)``.

    Parameters
    ----------
    store : str or Path
        The result store directory.
    sweep : str, optional
        Only the points of this sweep id.
    where : str, optional
        A ``--where`` filter (docs/sweeps.md).

    Returns
    -------
    pandas.DataFrame
        One row per run: run id, status, parameters, metrics, ``file``.
    """
    return Store(store).runs(sweep=sweep, where=where)


def open_result(path_or_run_id: str | Path, store: str | Path = "results"):
    """Open a result file by path, or by run id (or a unique prefix of one) in ``store``.

    Parameters
    ----------
    path_or_run_id : str or Path
        A file name (an existing path, or anything ending in ``.h5``), else a run id.
    store : path
        The result store searched for a run id.

    Returns
    -------
    flexrun.io.hdf5.ResultFile
        With :meth:`~flexrun.io.hdf5.ResultFile.to_xarray` and
        :meth:`~flexrun.io.hdf5.ResultFile.to_dataframe`.

    Raises
    ------
    StoreError
        No such file or run, an ambiguous prefix, or not a flexrun result.
    """
    p = Path(path_or_run_id)
    if _exists(p) or p.suffix == ".h5":
        if not _exists(p):
            raise StoreError(f"{_shown(p)}: no such file")
        return _hdf5().read_result(p)
    return _hdf5().read_result(Store(store).find(str(path_or_run_id)))
