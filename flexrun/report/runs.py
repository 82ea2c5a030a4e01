"""The runs a report draws: result files resolved from paths, with labels and parameters.

A :class:`Run` wraps a :class:`~flexrun.io.hdf5.ResultFile` with what the figure builders
need (time, number of links and modes, which joints are flexible, the config as data) and
a label that is unique within the report.

A set of more than :data:`SAMPLE_RUNS` runs (a sweep or a directory) that the store's index
knows unchanged is read from the index: each run's attributes, config and metrics, its
datasets only when a page draws them (:func:`sample_runs`: the pages of time series draw
a bounded sample; the metric pages use every run), so a report of 10,000 runs does not
read 10,000 files.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.errors import StoreError
from flexrun.io.hdf5 import ResultFile, read_result
from flexrun.io.index import keep_configs, whole_entries
from flexrun.io.manifest import Manifest
from flexrun.io.store import Store, result_files
from flexrun.util.dotted import flatten

__all__ = ["Run", "column", "Factor", "Source", "read_runs", "resolve_input", "varied_factors",
           "assign_labels", "common_label", "common_words", "sweep_method", "parameter_unit",
           "group_key", "group_runs", "sample_runs", "SAMPLE_RUNS"]

#: A set of more runs than this is read from the store's index (datasets on demand), and
#: the pages of time series draw this many of them (:func:`sample_runs`).
SAMPLE_RUNS = 200


#: Units of config fields, by the last name of the dotted path.
_PARAM_UNITS = {
    "length": "m", "rho": "kg/m", "EI": "N m²", "damping": "N m s", "Ir": "kg m²", "G": "-",
    "ks": "N m/rad", "hub_mass": "kg", "mass": "kg", "inertia": "kg m²", "amplitude": "N m",
    "duration": "s", "t0": "s", "switch": "-", "dt": "s", "t_end": "s", "output_dt": "s",
    "rtol": "-", "atol": "-", "t_d": "s", "theta0": "rad", "thetaf": "rad", "theta": "rad",
    "alpha": "rad", "theta_dot": "rad/s", "alpha_dot": "rad/s", "n_modes": "-",
    "saturation": "N m", "path_extend": "s", "settle_band": "rad", "accel_weight": "s⁴",
    "path_accel_weight": "s⁴",
}


def parameter_unit(key: str) -> str:
    """Unit of a dotted config path (``"links.0.EI"`` -> ``"N m²"``); ``-`` when unknown."""
    names = [p for p in key.split(".") if not p.isdigit()]
    for name in reversed(names):
        if name in _PARAM_UNITS:
            return _PARAM_UNITS[name]
    return "-"


@dataclass
class Run:
    """One result as the report sees it.

    Attributes
    ----------
    result : ResultFile
    label : str
        Unique within the report (the config's label, disambiguated when needed).
    config : dict
        The resolved config stored in the file (empty when unreadable).
    swept : tuple of str
        The swept parameters of the sweep the run came from (from its manifest).
    sweep_id : str
        The sweep the run came from ("" when given as a file or directory).
    sweep_method : str
        The sweep's sampling method (``"grid"``, ``"random"``, ``"lhs"``; "" when unknown).
    """

    result: ResultFile
    label: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    swept: tuple[str, ...] = ()
    sweep_id: str = ""
    sweep_method: str = ""

    def __post_init__(self):
        if not self.config:
            try:
                self.config = self.result.config_data()
            except StoreError:  # a result without a readable config still plots
                self.config = {}
        if not self.label:
            self.label = self.result.label

    # ---------------------------------------------------------------- identity
    @property
    def base_label(self) -> str:
        """The label stored in the file (the config's ``name`` or the model)."""
        return self.result.label

    @property
    def run_id(self) -> str:
        return self.result.run_id

    @property
    def config_hash(self) -> str:
        return str(self.result.attrs.get("config_hash", ""))

    @property
    def version(self) -> str:
        return str(self.result.attrs.get("flexrun_version", "?"))

    @property
    def preset(self) -> str | None:
        p = self.config.get("preset")
        return str(p) if p else None

    @property
    def open_loop(self) -> bool:
        return str(self.result.attrs.get("controller", "open-loop")) == "open-loop"

    # ---------------------------------------------------------------- shape
    @property
    def t(self) -> np.ndarray:
        """Time [s], shape (N,)."""
        return self.result.time

    @property
    def n(self) -> int:
        """Number of links."""
        theta = self.get("states/theta")
        if theta is not None:
            return int(theta.shape[1])
        return self.result.n_links

    @property
    def n_modes(self) -> int:
        q = self.get("states/q")
        return int(q.shape[2]) if q is not None and q.ndim == 3 else 0

    @property
    def flexible(self) -> np.ndarray:
        """Which joints are flexible, shape (n,) bool (from the config, else from the data)."""
        joints = self.config.get("joints")
        if isinstance(joints, list) and len(joints) == self.n:
            return np.array([j.get("type") == "flexible" for j in joints])
        d = self.get("outputs/joint_deflection")
        if d is None:
            return np.zeros(self.n, bool)
        return np.any(d != 0, axis=0)

    @property
    def has_reference(self) -> bool:
        return self.get("reference/theta_d") is not None

    def get(self, key: str) -> np.ndarray | None:
        """A dataset by result-file path, or None when the file does not hold it."""
        return self.result.data.get(key.lstrip("/"))

    def energy(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(E - E0, W_in - W_d)`` [J], each (N,), or None without energy data."""
        e = "outputs/energy/"
        parts = [self.get(e + k) for k in ("kinetic", "potential", "input_work", "dissipated")]
        if any(p is None for p in parts):
            return None
        T, U, W_in, W_d = parts
        E = T + U
        return E - E[0], W_in - W_d


def column(key: str, *index: int):
    """A getter ``run -> dataset[:, *index]`` (None when the run lacks it)."""
    def get(run: Run):
        a = run.get(key)
        if a is None:
            return None
        try:
            return a[(slice(None), *index)]
        except IndexError:
            return None
    return get


@dataclass
class Source:
    """The result files one input names.

    Attributes
    ----------
    files : list of Path
    swept : tuple of str
        The swept parameters, when the input is a sweep with a manifest.
    is_set : bool
        A directory or a sweep (its runs are ordered by their parameters), not one file.
    notes : list of str
        What was left out (points without results).
    sweep_id, method : str
        The sweep's id and sampling method (when the input is a sweep).
    """

    files: list[Path]
    swept: tuple[str, ...] = ()
    is_set: bool = False
    notes: list[str] = field(default_factory=list)
    sweep_id: str = ""
    method: str = ""


def resolve_input(item: str | Path, store: str | Path = "results") -> Source:
    """The result files of one input: a file, a directory (every ``*.h5`` below), a sweep
    manifest (``STORE/sweeps/<id>.json``), a sweep id or a run id (or unique prefix) of
    ``store`` (resolved by :meth:`flexrun.io.store.Store.resolve`).

    Raises
    ------
    StoreError
        An input that is none of these, an ambiguous prefix, a directory or sweep without
        results.
    """
    p = Store(store).resolve(item)
    if p.is_dir():
        found = result_files(p)
        if not found:
            raise StoreError(f"{p}: no result files (*.h5) in this directory")
        return Source(found, is_set=True)
    if p.suffix.lower() != ".json":
        return Source([p])
    return _sweep_source(p)


def _sweep_source(path: Path) -> Source:
    m, files = Manifest.read(path)
    root = path.parent.parent
    present = [f for f in files if f.exists()]
    if not present:
        raise StoreError(f"sweep {m.sweep_id}: none of its {len(files)} points has a result "
                         f"in {root}")
    notes = []
    if len(present) < len(files):
        notes.append(f"sweep {m.sweep_id}: {len(present)} of {len(files)} points have "
                     f"results in {root}")
    definition = m.identity.get("definition", {})
    swept = tuple(definition.get("params", {}))
    return Source(present, swept, True, notes, m.sweep_id, str(definition.get("method", "")))


def read_runs(inputs: Iterable[str | Path | ResultFile | Run], store: str | Path = "results",
              notes: list[str] | None = None) -> list[Run]:
    """Read every result named by ``inputs`` into :class:`Run` objects with unique labels.

    Results without any time sample (a run that failed before its first step) are left
    out; so are files of a directory or sweep that are not readable results (a named file
    that is not a result is an error). Runs of a directory or sweep are ordered by their
    parameters.

    Parameters
    ----------
    inputs : iterable
        Paths (files, directories, manifests), sweep ids, ResultFile or Run objects.
    store : path
        The store in which sweep ids are looked up.
    notes : list, optional
        Receives one line per input that was left out or incomplete.

    Raises
    ------
    StoreError
        No usable result at all, or a named input that is not one.
    """
    notes = [] if notes is None else notes
    runs: list[Run] = []
    seen: set[str] = set()
    folders: dict[Path, str] = {}
    for item in inputs:
        if isinstance(item, Run):
            runs.append(item)
            continue
        if isinstance(item, ResultFile):
            runs.append(Run(item))
            continue
        src = resolve_input(item, store)
        notes += src.notes
        found, parsed = [], []
        indexed = whole_entries(src.files, config=True) if src.is_set else {}
        lazy = len(src.files) > SAMPLE_RUNS   # datasets read when a page draws them
        for path in src.files:
            real = _real(path, folders)
            if real in seen:
                continue
            seen.add(real)
            try:
                entry = indexed.get(path)
                result = (ResultFile.from_entry(path, entry, lazy=lazy) if entry is not None
                          else read_result(path))
                run = Run(result, config=_json_config(entry), swept=src.swept,
                          sweep_id=src.sweep_id, sweep_method=src.method)
                if entry is not None and entry.config is None and run.config:
                    parsed.append((path, entry, run.config))
                found.append(run)
            except StoreError as exc:
                if not src.is_set:
                    raise
                notes.append(f"skipped {exc}")
        keep_configs(parsed)   # entries of before the index kept configs: parsed once
        runs += _sorted_by_parameters(found) if src.is_set else found
    # an ok run has its samples (no need to read an unread one to know it)
    empty = {id(r) for r in runs if not (_unread(r) and r.result.status == "ok")
             and len(r.t) == 0}
    notes += [f"skipped {r.result.path}: no data ({r.result.status})" for r in runs
              if id(r) in empty]
    runs = [r for r in runs if id(r) not in empty]
    if not runs:
        raise StoreError("no result with data to report")
    assign_labels(runs)
    return runs


def _json_config(entry) -> dict[str, Any]:
    """The parsed config an index entry keeps (``{}``: none, the run parses its file's)."""
    cfg = None if entry is None else entry.config
    return dict(cfg) if isinstance(cfg, dict) else {}


def _real(path: Path, folders: dict[Path, str]) -> str:
    """``path`` with its folder resolved (each folder once: a sweep's 10,000 files are in
    one) and its name, or the resolved file itself when it is a link."""
    if path.is_symlink():
        return str(path.resolve())
    folder = folders.get(path.parent)
    if folder is None:
        folder = folders[path.parent] = str(path.parent.resolve())
    return os.path.join(folder, path.name)


def _unread(run: Run) -> bool:
    """Whether the run's datasets have not been read yet (an index-only run)."""
    return getattr(run.result, "loaded", True) is False


def sample_runs(runs: Sequence[Run], limit: int | None = None) -> list[Run]:
    """At most ``limit`` of ``runs``, evenly spaced in their order (a sweep's runs are in
    the order of their parameters), the first and the last included: the runs whose time
    series the response, control, energy, snapshot, kinematics and analysis pages draw
    when a report has more (the metric pages use every run). All of them when there are
    no more than ``limit`` (default :data:`SAMPLE_RUNS`)."""
    limit = SAMPLE_RUNS if limit is None else limit
    n = len(runs)
    if n <= limit:
        return list(runs)
    if limit < 2:
        return list(runs[:limit])
    picks = sorted({round(i * (n - 1) / (limit - 1)) for i in range(limit)})
    return [runs[i] for i in picks]


def _sorted_by_parameters(runs: list[Run]) -> list[Run]:
    """Runs of a directory in the order of their varied parameters' values."""
    factors = varied_factors(runs)

    def key(i: int) -> tuple:
        return tuple((0, f.values[i], "") if f.numeric else (1, 0.0, str(f.values[i]))
                     for f in factors)

    return [runs[i] for i in sorted(range(len(runs)), key=key)]


# ---------------------------------------------------------------------------- groups
def group_key(run: Run) -> tuple:
    """What the runs drawn on the same axes share: the model (preset), the structure
    (number of links, which joints are flexible, modes per link) and the excitation (the
    input's type, whether the run tracks a reference).

    Runs that differ in any of these are never overlaid: Model I against Model II, or a
    bang-bang response against a tracking run, would compare curves of different systems.
    """
    inp = run.config.get("input")
    kind = str(inp.get("type", "")) if isinstance(inp, dict) else ""
    return (run.preset or "", run.n, tuple(bool(x) for x in run.flexible), run.n_modes, kind,
            run.has_reference)


def group_runs(runs: Sequence[Run], separate: bool = False) -> list[list[Run]]:
    """The runs split into the sets drawn together (:func:`group_key`), in the order of
    their first run; ``separate``: every run alone."""
    if separate:
        return [[r] for r in runs]
    groups: dict[tuple, list[Run]] = {}
    by_signature: dict[tuple, tuple] = {}
    for r in runs:
        if _unread(r):   # one run read per distinct structure, not every run
            sig = _structure_signature(r)
            if sig not in by_signature:
                by_signature[sig] = group_key(r)
            key = by_signature[sig]
        else:
            key = group_key(r)
        groups.setdefault(key, []).append(r)
    return list(groups.values())


def _structure_signature(run: Run) -> tuple:
    """The run's config without its real numbers and its name: runs whose configs differ
    only in real numbers (masses, lengths, stiffnesses, times) have the same
    :func:`group_key` (preset, number of links and modes, joint types, input type and a
    reference are text, integers or the shape of the config), so only one of them needs
    its datasets read to know it."""
    return tuple(sorted((k, repr(v)) for k, v in _flat_config(run).items()
                        if not isinstance(v, float) and k != "name"))


def _flat_config(run: Run) -> dict[str, Any]:
    """The run's config without ``sweep``, flattened (``links.0.EI``), made once per run
    and config (the pages of a report ask for it several times)."""
    cached = run.__dict__.get("_flat")
    if cached is None or cached[0] is not run.config:
        cached = (run.config, flatten({k: v for k, v in run.config.items() if k != "sweep"}))
        run.__dict__["_flat"] = cached
    return cached[1]


# ---------------------------------------------------------------------------- parameters
@dataclass
class Factor:
    """A parameter that varies across runs (with the parameters that vary with it).

    Attributes
    ----------
    key : str
        Dotted config path shown (``"payload.mass"``).
    keys : list of str
        Every config path that varies in step with ``key`` (``key`` first).
    values : list
        The value of ``key`` in each run (None where a run does not set it).
    """

    key: str
    keys: list[str]
    values: list[Any]

    @property
    def numeric(self) -> bool:
        # computed once per list of values (sorting 10,000 runs asks for it per run)
        cached = self.__dict__.get("_numeric")
        if cached is None or cached[0] is not self.values:
            cached = (self.values, all(isinstance(v, int | float) and not isinstance(v, bool)
                                       for v in self.values))
            self.__dict__["_numeric"] = cached
        return cached[1]

    def levels(self) -> list[Any]:
        """Distinct values, sorted when they can be."""
        distinct = list(dict.fromkeys(_hashable(v) for v in self.values))
        try:
            return sorted(distinct)
        except TypeError:
            return distinct


def _hashable(v: Any) -> Any:
    return "none" if v is None else v


_IGNORED = ("name", "label")


def varied_factors(runs: Sequence[Run]) -> list[Factor]:
    """The parameters whose values differ between runs, co-varying ones merged.

    Two parameters co-vary when they split the runs into the same groups (preset ``I`` /
    ``II`` together with joint type ``rigid`` / ``flexible``, gear ratio and stiffness);
    a parameter whose value follows from a finer one's (the joint type from the preset
    among Models I-IV) joins that one. Each group is one factor, shown under its most
    descriptive key: a swept key (from the sweep's manifest or the config's ``sweep``
    table), else ``preset``, else the first in config order.
    """
    if len(runs) < 2:
        return []
    flat = [_flat_config(r) for r in runs]
    keys = list(dict.fromkeys(k for f in flat for k in f))
    varying = []
    for k in keys:
        if k in _IGNORED:
            continue
        vals = [_hashable(f.get(k)) for f in flat]
        if len(set(map(repr, vals))) > 1:
            varying.append(k)
    swept = {k for r in runs for k in r.swept}
    for r in runs:
        table = r.config.get("sweep")
        if isinstance(table, dict) and isinstance(table.get("params"), dict):
            swept |= set(table["params"])
    sweep_text = " ".join(repr(r.config.get("sweep", "")) for r in runs)
    # Parameters that split the runs the same way are one factor, except swept ones: each
    # swept parameter is a factor of its own (random and LHS samples give every parameter
    # a distinct value in every run, so their partitions coincide).
    groups: dict[tuple, list[str]] = {}
    partition_of: dict[tuple, tuple] = {}
    for k in varying:
        vals = [repr(f.get(k)) for f in flat]
        first: dict[str, int] = {}
        partition = tuple(first.setdefault(v, len(first)) for v in vals)
        gid = (partition, k) if k in swept else (partition, "")
        groups.setdefault(gid, []).append(k)
        partition_of[gid] = partition
    # A factor whose value is a function of a finer factor's value (joint type given the
    # preset) is not a parameter of its own: it joins the finer factor.
    parts = list(groups)
    n_levels = {p: len(set(partition_of[p])) for p in parts}
    members: dict[tuple, list[str]] = {p: list(groups[p]) for p in parts}
    for p in sorted(parts, key=lambda p: n_levels[p]):
        if p[1]:
            continue
        finer = [a for a in parts if a in members and a is not p and n_levels[a] > n_levels[p]
                 and len(set(zip(partition_of[a], partition_of[p], strict=True)))
                 == n_levels[a]]
        if finer and p in members:
            target = max(finer, key=lambda a: n_levels[a])
            members[target] += members.pop(p)
    factors = []
    for ks in members.values():
        ranked = [(0 if k in swept or k in sweep_text else 1 if k == "preset" else 2, i, k)
                  for i, k in enumerate(ks)]
        ordered = [k for *_, k in sorted(ranked)]
        factors.append(Factor(ordered[0], ordered, [f.get(ordered[0]) for f in flat]))
    return factors


def assign_labels(runs: Sequence[Run]) -> None:
    """Give every run a label that says what tells it apart from the others.

    A label is the part of the stored name that differs (``"Model IV computed torque"``,
    ``"Model IV composite"`` -> ``"computed torque"``, ``"composite"``; a sweep's
    ``name [key=value]`` points lose the brackets) followed by the varied parameters that
    the name does not already tell, as ``key = value unit`` (``payload.mass = 0.15 kg``).
    When every run has the same name (a sweep) the label is the parameter values alone and
    :func:`common_label` gives the shared name for titles. Labels are unique (the run id is
    appended where nothing else differs) and are never shortened here.
    """
    # a sweep names its points "<name> [key=value, ...]": the part before the brackets
    base = [re.sub(r"\s*\[[^\]]*\]$", "", r.base_label) or r.base_label for r in runs]
    distinct = list(dict.fromkeys(base))
    short = dict(zip(distinct, _differing_words(distinct), strict=True))
    factors = [f for f in varied_factors(runs) if not _follows_from(base, f.values)]
    for i, r in enumerate(runs):
        parts = [short[base[i]]] if len(distinct) > 1 else []
        parts += [_described(f.key, f.values[i], parameter_unit(f.key)) for f in factors[:3]]
        r.label = ", ".join(parts) if parts else base[i]
    counts = Counter(r.label for r in runs)
    for r in runs:
        if counts[r.label] > 1:
            r.label = f"{r.label} [{r.run_id[:8]}]"


def _follows_from(names: Sequence[str], values: Sequence[Any]) -> bool:
    """Whether ``values`` is the same for every run of the same name and the names are not
    all equal (the name already tells the value: a controller named in the run's name)."""
    if len(set(names)) < 2:
        return False
    seen: dict[str, str] = {}
    return all(seen.setdefault(n, repr(v)) == repr(v) for n, v in zip(names, values,
                                                                      strict=True))


def _described(key: str, value: Any, unit: str) -> str:
    """``"payload.mass = 0.15 kg"`` (no unit for ``-`` and for text values)."""
    text = _fmt_value(value)
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    return f"{key} = {text}" + (f" {unit}" if numeric and unit not in ("", "-") else "")


def _differing_words(labels: Sequence[str]) -> list[str]:
    """The labels without the words all of them start or end with ("Model IV composite",
    "Model IV LQR" -> "composite", "LQR"); the whole labels when nothing would be left."""
    if len(labels) < 2:
        return list(labels)
    words = [lb.split() for lb in labels]
    head = 0
    while all(len(w) > head + 1 for w in words) and len({w[head] for w in words}) == 1:
        head += 1
    tail = 0
    while (all(len(w) > head + tail + 1 for w in words)
           and len({w[-1 - tail] for w in words}) == 1):
        tail += 1
    out = [" ".join(w[head:len(w) - tail]) for w in words]
    return out if len(set(out)) == len(out) and all(out) else list(labels)


def common_words(runs: Sequence[Run]) -> str:
    """The words every run's stored label starts with ("Model IV"), "" when none."""
    words = [r.base_label.split() for r in runs]
    head = []
    for group in zip(*words, strict=False):
        if len(set(group)) != 1:
            break
        head.append(group[0])
    return " ".join(head)


def common_label(runs: Sequence[Run]) -> str | None:
    """The label a figure title names: the run's, or the one all runs share (else None)."""
    if len(runs) == 1:
        return runs[0].base_label
    base = {r.base_label for r in runs}
    if len(base) == 1:
        return f"{base.pop()} ({len(runs)} runs)"
    head = common_words(runs)
    return f"{head} ({len(runs)} runs)" if head else None


def _short_names(keys: Sequence[str]) -> list[str]:
    """The shortest dotted tails that still tell ``keys`` apart (``payload.mass`` ->
    ``mass``, ``links.0.EI`` -> ``EI``; ``links.0.EI`` and ``links.1.EI`` stay whole)."""
    for depth in range(1, 4):
        tails = [".".join(k.split(".")[-depth:]) for k in keys]
        if len(set(tails)) == len(tails) and not any(t.isdigit() for t in tails):
            return tails
    return list(keys)


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def sweep_method(runs: Sequence[Run], factors: Sequence[Factor]) -> str:
    """How the runs sample their factors: ``"grid"`` or ``"samples"`` (random, LHS).

    From the sweep manifest when the runs came from one; else a grid when every
    combination of the factors' levels occurs (a full factorial), samples otherwise.
    """
    methods = {r.sweep_method for r in runs if r.sweep_method}
    if not methods:
        methods = {str(r.config["sweep"].get("method", "")) for r in runs
                   if isinstance(r.config.get("sweep"), dict)} - {""}
    if methods:
        return "grid" if methods == {"grid"} else "samples"
    if len(factors) < 2:
        return "grid"
    combos = {tuple(repr(f.values[i]) for f in factors) for i in range(len(runs))}
    full = int(np.prod([len(f.levels()) for f in factors]))
    return "grid" if len(combos) == full else "samples"
