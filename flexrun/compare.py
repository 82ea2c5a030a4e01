"""Compare result files as time series: the engine under ``flexrun compare`` and CI baselines.

Two results of the same model and layout are compared dataset by dataset (every dataset of
spec section 10 the baseline holds, and every metric):

- **Time grids are aligned.** Both series are evaluated on the coarser of the two grids
  (inside the time window); the finer one is linearly interpolated onto it. When the
  grids coincide nothing is interpolated.
- **Errors are relative to each signal's own range.** For every component ``c`` of a time
  series (one link, one mode) the error ``|new - base|`` is judged against
  ``atol + rtol * range_c``, where ``range_c = max - min`` of the baseline component over
  the window. A phase error at a zero crossing of an oscillation is therefore measured
  against the amplitude of the oscillation, not against the (vanishing) local value.
  Static arrays (``/modes``) and metrics, which have no range, are judged against their
  magnitude (metrics that are snapshots of a time series, e.g. ``final_tip_deflection``,
  against the range of that series).
- **Max and RMS norms** are both reported; ``norm`` selects which one is judged.
- **Per-dataset tolerances**: ``tolerances={"states/q": (1e-4, 0), "metrics/*": ...}`` with
  exact names or shell-style patterns.

Outcomes (and ``flexrun compare`` exit codes): ``pass`` (0), ``regression`` (1: a dataset
beyond tolerance, a run that failed, a run missing from a directory), ``incomparable`` (2:
another schema or model, other shapes, a dataset missing, time spans that do not overlap).

Example::

    from flexrun.compare import compare_paths
    cmp = compare_paths("tests/baselines/model4_bangbang.h5", "results/410dfca3e46495fc.h5",
                        rtol=1e-6, tolerances={"states/q*": (1e-5, 0.0)})
    print(cmp.format())
    cmp.exit_code        # 0, 1 or 2
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexrun.errors import StoreError
from flexrun.io.atomic import atomic_path
from flexrun.util.dotted import flatten
from flexrun.util.jsonsafe import json_safe
from flexrun.util.timestamps import utc_timestamp
from flexrun.util.tomlvalues import parse_stored_config

__all__ = ["Tolerance", "ToleranceTable", "Row", "RunComparison", "Comparison",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "BUILTIN_TOLERANCES", "EXIT_CODES",
           "compare_results", "compare_paths", "parse_window", "parse_tolerance",
           "result_files", "run_files", "manifest_files", "write_baseline"]

#: Default relative tolerance (fraction of each signal's range).
DEFAULT_RTOL = 1e-6
#: Default absolute tolerance (in each dataset's own units).
DEFAULT_ATOL = 1e-12
#: Exit code of each outcome.
EXIT_CODES = {"pass": 0, "regression": 1, "missing": 1, "incomparable": 2}
_SEVERITY = ("pass", "regression", "missing", "incomparable")


# ------------------------------------------------------------------------------ tolerances
@dataclass(frozen=True)
class Tolerance:
    """``|new - base| <= atol + rtol * scale`` with ``scale`` the signal's range or magnitude."""

    rtol: float
    atol: float

    def allowed(self, scale: np.ndarray) -> np.ndarray:
        return self.atol + self.rtol * np.asarray(scale, float)


#: Tolerances that apply unless the caller names the dataset. The energy residual is a
#: ratio of a truncation error to the energy scale (1e-10 .. 1e-6 in the paper's cases); it
#: is a regression when it grows, not when its last digits move.
BUILTIN_TOLERANCES: dict[str, Tolerance] = {
    "metrics/energy_residual": Tolerance(rtol=0.1, atol=1e-9),
}


class ToleranceTable:
    """Tolerance of each dataset: exact names, then patterns (last given wins), then defaults.

    Parameters
    ----------
    rtol, atol : float
        Defaults for every dataset not named.
    overrides : mapping or sequence of (pattern, (rtol, atol))
        Dataset names (``"states/q"``, ``"metrics/peak_torque"``) or shell patterns
        (``"states/*"``). A leading ``/`` is ignored.
    builtin : bool
        Apply :data:`BUILTIN_TOLERANCES` for datasets the overrides do not name.
    """

    def __init__(self, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 overrides: Mapping[str, Any] | Sequence[tuple[str, Any]] = (),
                 builtin: bool = True):
        self.default = Tolerance(float(rtol), float(atol))
        items = overrides.items() if isinstance(overrides, Mapping) else overrides
        self.overrides = [(p.lstrip("/"), _as_tolerance(t)) for p, t in items]
        self.builtin = builtin

    def __call__(self, name: str) -> Tolerance:
        name = name.lstrip("/")
        for pattern, tol in reversed(self.overrides):
            if pattern == name:
                return tol
        for pattern, tol in reversed(self.overrides):
            if fnmatch.fnmatchcase(name, pattern):
                return tol
        if self.builtin and name in BUILTIN_TOLERANCES:
            return BUILTIN_TOLERANCES[name]
        return self.default

    def unused(self, names: Iterable[str]) -> list[str]:
        """Override patterns that match none of ``names`` (likely typos)."""
        names = list(names)
        return [p for p, _ in self.overrides
                if not any(p == n or fnmatch.fnmatchcase(n, p) for n in names)]


def _as_tolerance(t: Any) -> Tolerance:
    if isinstance(t, Tolerance):
        return t
    rtol, atol = t
    return Tolerance(float(rtol), float(atol))


def parse_tolerance(text: str) -> tuple[str, Tolerance]:
    """Parse ``DATASET=RTOL,ATOL`` (or ``DATASET=RTOL``, atol 0) from the command line.

    Raises
    ------
    ValueError
        With a message naming the bad part.
    """
    if "=" not in text:
        raise ValueError(f"{text!r}: expected DATASET=RTOL,ATOL")
    name, _, values = text.partition("=")
    name = name.strip().lstrip("/")
    if not name:
        raise ValueError(f"{text!r}: empty dataset name")
    parts = [p.strip() for p in values.split(",")]
    if len(parts) not in (1, 2):
        raise ValueError(f"{text!r}: expected RTOL,ATOL after '='")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{text!r}: tolerances must be numbers") from None
    if any(not math.isfinite(v) or v < 0 for v in nums):
        raise ValueError(f"{text!r}: tolerances must be finite and >= 0")
    return name, Tolerance(nums[0], nums[1] if len(nums) == 2 else 0.0)


def parse_window(text: str | None) -> tuple[float, float] | None:
    """Parse ``T0:T1`` (either side may be empty) into ``(t0, t1)`` in seconds."""
    if text is None or text == "":
        return None
    if ":" not in text:
        raise ValueError(f"window {text!r}: expected T0:T1 (either side may be empty)")
    a, _, b = text.partition(":")
    try:
        t0 = float(a) if a.strip() else -math.inf
        t1 = float(b) if b.strip() else math.inf
    except ValueError:
        raise ValueError(f"window {text!r}: T0 and T1 must be numbers") from None
    if not t0 < t1:
        raise ValueError(f"window {text!r}: T0 must be below T1")
    return t0, t1


# ------------------------------------------------------------------------------ results
@dataclass
class Row:
    """The comparison of one dataset or metric.

    Attributes
    ----------
    name : str
        Dataset path (``"states/q"``) or ``"metrics/<name>"``.
    kind : str
        ``"series"`` (a time series), ``"static"`` (``/modes``) or ``"metric"``.
    max_abs, rms_abs : float
        Largest and RMS absolute error of the worst component, in the dataset's units.
    max_rel, rms_rel : float
        The same divided by the component's scale (range over the window for a series,
        magnitude otherwise); ``inf`` when the scale is zero and the error is not.
    scale : float
        Scale of the worst component.
    t_worst : float or None
        Time of the largest error [s] (series only).
    index : tuple of int
        Component of the largest error (``(link, mode)`` for ``states/q``).
    rtol, atol : float
        The tolerance applied.
    passed : bool
    """

    name: str
    kind: str
    max_abs: float
    rms_abs: float
    max_rel: float
    rms_rel: float
    scale: float
    t_worst: float | None
    index: tuple[int, ...]
    rtol: float
    atol: float
    passed: bool

    @property
    def where(self) -> str:
        parts = []
        if self.t_worst is not None:
            parts.append(f"t={self.t_worst:.4g} s")
        if self.index:
            parts.append("[" + ",".join(str(i) for i in self.index) + "]")
        return " ".join(parts) or "-"


@dataclass
class RunComparison:
    """The comparison of one baseline run with one new run.

    Attributes
    ----------
    baseline, new : Path or None
        ``new`` is None for a run missing from the new directory.
    run_id, label : str
    status : str
        ``"pass"``, ``"regression"``, ``"incomparable"`` or ``"missing"``.
    reasons : list of str
        Why the run is not a pass (incomparable layout, failed run, missing).
    notes : list of str
        Information that does not change the outcome (config differences, extra datasets).
    rows : list of Row
    matched_by : str
        ``"file"``, ``"run_id"``, ``"config_hash"`` or ``"parameters"``.
    """

    baseline: Path | None
    new: Path | None
    run_id: str = ""
    label: str = ""
    status: str = "pass"
    reasons: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    rows: list[Row] = field(default_factory=list)
    matched_by: str = "file"

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]

    @property
    def failures(self) -> list[Row]:
        return [r for r in self.rows if not r.passed]

    def row(self, name: str) -> Row:
        """The row of dataset ``name`` (KeyError when absent)."""
        for r in self.rows:
            if r.name == name.lstrip("/"):
                return r
        raise KeyError(name)


@dataclass
class Comparison:
    """The comparison of two files or two directories.

    Attributes
    ----------
    baseline, new : Path
    runs : list of RunComparison
        One per baseline run (missing runs included).
    extra : list of Path
        New runs no baseline run matched (reported, not a failure).
    settings : dict
        Tolerances, norm and window used.
    """

    baseline: Path
    new: Path
    runs: list[RunComparison]
    extra: list[Path] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        worst = "pass"
        for r in self.runs:
            if _SEVERITY.index(r.status) > _SEVERITY.index(worst):
                worst = r.status
        if not self.runs:
            worst = "incomparable"
        return "regression" if worst == "missing" else worst

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json`` (NaN and infinities as ``None``, :mod:`~flexrun.util`)."""
        def run_dict(r: RunComparison) -> dict[str, Any]:
            d = {k: v for k, v in asdict(r).items() if k != "rows"}
            d["baseline"] = str(r.baseline) if r.baseline else None
            d["new"] = str(r.new) if r.new else None
            d["exit_code"] = r.exit_code
            d["rows"] = [dict(asdict(row), where=row.where, index=list(row.index))
                         for row in r.rows]
            return d

        out = {"baseline": str(self.baseline), "new": str(self.new), "status": self.status,
               "exit_code": self.exit_code, "settings": self.settings,
               "runs": [run_dict(r) for r in self.runs],
               "extra": [str(p) for p in self.extra],
               "n_runs": len(self.runs),
               "n_missing": sum(r.status == "missing" for r in self.runs)}
        return json_safe(out)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def format(self, verbose: bool = True) -> str:
        """A text table per run (all rows when ``verbose``, else only failures)."""
        lines: list[str] = []
        for r in self.runs:
            lines.append(_format_run(r, verbose))
        for p in self.extra:
            lines.append(f"extra run (no baseline): {p}")
        n_bad = sum(r.status != "pass" for r in self.runs)
        lines.append(f"{self.status.upper()}: {len(self.runs) - n_bad}/{len(self.runs)} runs "
                     f"pass" + (f", {len(self.extra)} extra" if self.extra else ""))
        return "\n".join(lines)


def _fmt(v: float) -> str:
    return f"{v:.3g}" if math.isfinite(v) else str(v)


def _format_run(r: RunComparison, verbose: bool) -> str:
    head = f"== {r.label or r.run_id}: {r.status.upper()}"
    head += f"\n   baseline {r.baseline}\n   new      {r.new}"
    if r.matched_by not in ("file",):
        head += f"  (matched by {r.matched_by})"
    out = [head]
    out += [f"   ! {m}" for m in r.reasons]
    out += [f"   - {m}" for m in r.notes]
    rows = r.rows if verbose else r.failures
    if rows:
        cols = ("dataset", "max err", "max/scale", "rms/scale", "worst at", "rtol", "atol", "")
        table = [cols] + [(row.name, _fmt(row.max_abs), _fmt(row.max_rel), _fmt(row.rms_rel),
                           row.where, _fmt(row.rtol), _fmt(row.atol),
                           "ok" if row.passed else "FAIL") for row in rows]
        widths = [max(len(t[i]) for t in table) for i in range(len(cols))]
        for t in table:
            out.append("   " + "  ".join(s.ljust(w) for s, w in zip(t, widths, strict=True))
                       .rstrip())
    return "\n".join(out)


# ------------------------------------------------------------------------------ core
def _components(a: np.ndarray) -> np.ndarray:
    """(N, ...) -> (N, k)."""
    return a.reshape(a.shape[0], -1) if a.ndim > 1 else a[:, None]


def _interp(t_src: np.ndarray, y_src: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of ``y_src`` (N, k) at ``t_dst`` (M,)."""
    if len(t_src) == 1:
        return np.repeat(y_src[:1], len(t_dst), axis=0)
    j = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    dt = t_src[j + 1] - t_src[j]
    w = np.divide(t_dst - t_src[j], dt, out=np.zeros_like(t_dst), where=dt > 0)
    w = np.clip(w, 0.0, 1.0)[:, None]
    return y_src[j] * (1.0 - w) + y_src[j + 1] * w


def _abs_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|a - b|`` with NaN equal to NaN and NaN against a number infinite."""
    d = np.abs(a - b)
    na, nb = np.isnan(a), np.isnan(b)
    d[na & nb] = 0.0
    d[na ^ nb] = np.inf
    return d


def _judge(name: str, kind: str, err: np.ndarray, scale: np.ndarray, tol: Tolerance,
           norm: str, t: np.ndarray | None, shape: tuple[int, ...]) -> Row:
    """A row from absolute errors ``err`` (M, k) and component scales ``scale`` (k,)."""
    max_c = np.max(err, axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        rms_c = np.sqrt(np.mean(err**2, axis=0))
    judged = max_c if norm == "max" else rms_c
    allowed = tol.allowed(scale)
    passed_c = judged <= allowed
    with np.errstate(divide="ignore", invalid="ignore"):
        closeness = np.where(allowed > 0, judged / allowed, np.where(judged > 0, np.inf, 0.0))
        rel_max = np.where(scale > 0, max_c / scale, np.where(max_c > 0, np.inf, 0.0))
        rel_rms = np.where(scale > 0, rms_c / scale, np.where(rms_c > 0, np.inf, 0.0))
    c = int(np.nanargmax(np.where(np.isnan(closeness), np.inf, closeness)))
    index = tuple(int(i) for i in np.unravel_index(c, shape)) if shape else ()
    t_worst = None
    if t is not None:
        t_worst = float(t[int(np.argmax(err[:, c]))])
    return Row(name, kind, float(max_c[c]), float(rms_c[c]), float(rel_max[c]),
               float(rel_rms[c]), float(scale[c]), t_worst, index, tol.rtol, tol.atol,
               bool(np.all(passed_c)))


#: Metrics that are snapshots of a time series: judged against that series' range.
_METRIC_SERIES = {
    "final_tip_deflection": "outputs/tip_deflection",
    "final_theta": "states/theta",
    "residual_tip_vibration": "outputs/tip_deflection",
    "final_tracking_error": "states/theta",
    "max_tracking_error": "states/theta",
    "rms_tracking_error": "states/theta",
}


def _series_range(res, key: str) -> np.ndarray | None:
    if key not in res.data or len(res.time) == 0:
        return None
    y = _components(np.asarray(res.data[key], float))
    return np.nanmax(y, axis=0) - np.nanmin(y, axis=0)


def _metric_scale(name: str, base_v: np.ndarray, new_v: np.ndarray, base) -> np.ndarray:
    scale = np.maximum(np.abs(base_v), np.abs(new_v))
    if name == "final_energy":
        e = base.data.get("outputs/energy/kinetic")
        u = base.data.get("outputs/energy/potential")
        if e is not None and u is not None and len(e):
            scale = np.maximum(scale, np.max(np.abs(e + u)))
    elif name in _METRIC_SERIES:
        rng = _series_range(base, _METRIC_SERIES[name])
        if rng is not None and rng.shape == scale.shape:
            scale = np.maximum(scale, rng)
    return scale


def _config_diff(base, new) -> list[str]:
    try:
        a, b = flatten(base.config_data()), flatten(new.config_data())
    except StoreError:  # config text is informative only
        return []
    keys = sorted(set(a) | set(b))
    diffs = [f"{k}: {a.get(k, '-')} -> {b.get(k, '-')}" for k in keys
             if a.get(k) != b.get(k) and k != "name" and not k.startswith("sweep")]
    if len(diffs) > 8:
        diffs = diffs[:8] + [f"... and {len(diffs) - 8} more"]
    return diffs


def _load(path_or_result):
    from flexrun.io.hdf5 import ResultFile, read_result

    if isinstance(path_or_result, ResultFile):
        return path_or_result
    return read_result(path_or_result)


def compare_results(baseline, new, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                    tolerances: Mapping[str, Any] | Sequence[tuple[str, Any]] = (),
                    window: tuple[float, float] | None = None, norm: str = "max",
                    ) -> RunComparison:
    """Compare one new result with its baseline.

    Parameters
    ----------
    baseline, new : path or ResultFile
    rtol, atol : float
        Default tolerance: ``|new - base| <= atol + rtol * scale`` per component.
    tolerances : mapping or sequence of (pattern, (rtol, atol))
        Per-dataset tolerances (see :class:`ToleranceTable`).
    window : (t0, t1), optional
        Compare time series only for ``t0 <= t <= t1`` [s].
    norm : {"max", "rms"}
        The error norm judged against the tolerance (both are reported).

    Returns
    -------
    RunComparison
    """
    if norm not in ("max", "rms"):
        raise ValueError(f"norm must be 'max' or 'rms', not {norm!r}")
    tol = tolerances if isinstance(tolerances, ToleranceTable) else ToleranceTable(
        rtol, atol, tolerances)
    b, n = _load(baseline), _load(new)
    rc = RunComparison(b.path, n.path, run_id=b.run_id, label=b.label)
    _check_identity(b, n, rc)
    if rc.status == "pass":
        _compare_series(b, n, tol, window, norm, rc)
    if rc.status == "pass":
        _compare_static(b, n, tol, rc)
        _compare_metrics(b, n, tol, rc)
    if rc.status == "pass" and rc.failures:
        rc.status = "regression"
        rc.reasons.append(f"{len(rc.failures)} dataset(s) beyond tolerance: "
                          + ", ".join(r.name for r in rc.failures[:6])
                          + (" ..." if len(rc.failures) > 6 else ""))
    names = [r.name for r in rc.rows]
    if rc.rows:
        for p in tol.unused(names):
            rc.notes.append(f"tolerance pattern {p!r} matches no dataset")
    return rc


def _incomparable(rc: RunComparison, why: str) -> None:
    rc.status = "incomparable"
    rc.reasons.append(why)


def _check_identity(b, n, rc: RunComparison) -> None:
    for key in ("schema", "model"):
        vb, vn = b.attrs.get(key), n.attrs.get(key)
        if vb != vn:
            _incomparable(rc, f"{key} differs: baseline {vb!r}, new {vn!r}")
    if b.status != "ok":
        _incomparable(rc, f"baseline run has status {b.status!r}")
    if rc.status != "pass":
        return
    if n.status != "ok":
        rc.status = "regression"
        err = (n.attrs.get("error") or "").strip().splitlines()
        rc.reasons.append(f"new run failed: {err[0] if err else n.status}")
        return
    rc.notes += [f"config {d}" for d in _config_diff(b, n)]


def _compare_series(b, n, tol: ToleranceTable, window, norm: str, rc: RunComparison) -> None:
    tb, tn = np.asarray(b.time, float), np.asarray(n.time, float)
    keys_b, keys_n = b.series_keys(), set(n.series_keys())
    missing = [k for k in keys_b if k not in keys_n]
    if missing:
        _incomparable(rc, "missing in new: " + ", ".join(missing))
    extra = sorted(keys_n - set(keys_b))
    if extra:
        rc.notes.append("extra in new (not compared): " + ", ".join(extra))
    for k in keys_b:
        if k in keys_n and b.data[k].shape[1:] != n.data[k].shape[1:]:
            _incomparable(rc, f"{k}: shape {b.data[k].shape[1:]} in baseline, "
                              f"{n.data[k].shape[1:]} in new")
    if rc.status != "pass":
        return
    t0, t1 = window if window is not None else (-math.inf, math.inf)
    lo, hi = max(t0, tb[0]), min(t1, tb[-1])
    if not lo <= hi:
        _incomparable(rc, f"window {t0:g}:{t1:g} s lies outside the baseline's "
                          f"{tb[0]:g}..{tb[-1]:g} s")
        return
    slack = 1e-9 * max(1.0, abs(tb[-1] - tb[0]))
    if tn[0] > lo + slack or tn[-1] < hi - slack:
        _incomparable(rc, f"new covers {tn[0]:g}..{tn[-1]:g} s, the comparison needs "
                          f"{lo:g}..{hi:g} s")
        return
    in_b = (tb >= lo - slack) & (tb <= hi + slack)
    in_n = (tn >= lo - slack) & (tn <= hi + slack)
    same_grid = len(tb) == len(tn) and np.allclose(tb, tn, rtol=0, atol=slack)
    if same_grid:
        grid, on_b = tb[in_b], True
    elif in_n.sum() < in_b.sum():
        grid, on_b = tn[in_n], False
    else:
        grid, on_b = tb[in_b], True
    if not same_grid:
        rc.notes.append(f"time grids differ ({len(tb)} and {len(tn)} samples): compared on "
                        f"the {'baseline' if on_b else 'new'} grid, {len(grid)} points")
    for k in keys_b:
        yb = _components(np.asarray(b.data[k], float))
        yn = _components(np.asarray(n.data[k], float))
        scale = np.nanmax(yb[in_b], axis=0) - np.nanmin(yb[in_b], axis=0)
        scale = np.where(np.isfinite(scale), scale, 0.0)
        if same_grid:
            eb, en = yb[in_b], yn[in_b]
        elif on_b:
            eb, en = yb[in_b], _interp(tn, yn, grid)
        else:
            eb, en = _interp(tb, yb, grid), yn[in_n]
        err = _abs_diff(en, eb)
        rc.rows.append(_judge(k, "series", err, scale, tol(k), norm, grid,
                              b.data[k].shape[1:]))


def _compare_static(b, n, tol: ToleranceTable, rc: RunComparison) -> None:
    nt = len(b.time)
    keys = sorted(k for k, v in b.data.items() if k != "time"
                  and (v.ndim == 0 or v.shape[0] != nt or k.startswith("modes/")))
    for k in keys:
        if k not in n.data:
            _incomparable(rc, f"missing in new: {k}")
            continue
        vb = np.atleast_1d(np.asarray(b.data[k], float))
        vn = np.atleast_1d(np.asarray(n.data[k], float))
        if vb.shape != vn.shape:
            _incomparable(rc, f"{k}: shape {vb.shape} in baseline, {vn.shape} in new")
            continue
        err = _abs_diff(vn.ravel(), vb.ravel())[None, :]
        scale = np.abs(vb.ravel())
        rc.rows.append(_judge(k, "static", err, scale, tol(k), "max", None, vb.shape))


def _compare_metrics(b, n, tol: ToleranceTable, rc: RunComparison) -> None:
    extra = sorted(set(n.metrics) - set(b.metrics))
    if extra:
        rc.notes.append("extra metrics in new (not compared): " + ", ".join(extra))
    for k in sorted(b.metrics):
        name = f"metrics/{k}"
        vb_raw = b.metrics[k]
        if isinstance(vb_raw, str):
            continue
        if k not in n.metrics:
            _incomparable(rc, f"missing in new: {name}")
            continue
        vb = np.atleast_1d(np.asarray(vb_raw, float))
        vn = np.atleast_1d(np.asarray(n.metrics[k], float))
        if vb.shape != vn.shape:
            _incomparable(rc, f"{name}: shape {vb.shape} in baseline, {vn.shape} in new")
            continue
        err = _abs_diff(vn.ravel(), vb.ravel())[None, :]
        scale = _metric_scale(k, vb.ravel(), vn.ravel(), b)
        rc.rows.append(_judge(name, "metric", err, scale, tol(name), "max", None,
                              vb.shape if vb.size > 1 else ()))


# ------------------------------------------------------------------------------ directories
def result_files(directory: str | Path) -> list[Path]:
    """Every ``*.h5`` result under ``directory`` (recursively, hidden entries skipped)."""
    root = Path(directory)
    out = []
    for p in sorted(root.rglob("*.h5")):
        rel = p.relative_to(root).parts
        if not any(part.startswith(".") for part in rel):
            out.append(p)
    return out


def manifest_files(path: str | Path) -> list[Path]:
    """The result files of a sweep manifest (``STORE/sweeps/<sweep_id>.json``) that exist.

    Raises
    ------
    StoreError
        The manifest cannot be read.
    """
    from flexrun.io.store import Manifest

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


def _identity(path: Path) -> dict[str, str]:
    """Run id, config hash and a parameter key of a result file, from its attributes only."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    except OSError as exc:
        raise StoreError(f"{path}: not a readable flexrun result ({exc})") from None
    key = ""
    try:
        cfg = parse_stored_config(a.get("config_toml", ""), where=str(path))
        params = {k: v for k, v in cfg.items() if k not in ("name", "sweep", "solver")}
        key = json.dumps(params, sort_keys=True)
    except Exception:  # noqa: BLE001 - unreadable config: cannot match by parameters
        pass
    return {"run_id": str(a.get("run_id", path.stem)), "config_hash": str(a.get("config_hash",
            "")), "parameters": key, "label": str(a.get("label", ""))}


def _match(base: list[Path], new: list[Path]) -> tuple[list[tuple[Path, Path | None, str]],
                                                         list[Path]]:
    """Pair baseline and new files by run id, then config hash, then parameters."""
    ib = {p: _identity(p) for p in base}
    inew = {p: _identity(p) for p in new}
    pairs: dict[Path, tuple[Path, str]] = {}
    free_new = list(new)
    for key in ("run_id", "config_hash", "parameters"):
        todo = [p for p in base if p not in pairs]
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
                free_new.remove(cands[0])
    out = [(p, pairs[p][0] if p in pairs else None, pairs[p][1] if p in pairs else "")
           for p in base]
    return out, free_new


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
                "tolerances": {p: list(_astuple(t)) for p, t in (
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
    pairs, extra = _match(base_files, new_files)
    runs = []
    for pb, pn, how in pairs:
        if pn is None:
            ident = _identity(pb)
            runs.append(RunComparison(pb, None, ident["run_id"], ident["label"], "missing",
                                      [f"no run in {new} matches {pb.name}"],
                                      matched_by=""))
            continue
        rc = compare_results(pb, pn, tolerances=table, window=window, norm=norm)
        rc.matched_by = how
        runs.append(rc)
    return Comparison(baseline, new, runs, extra, settings)


def _astuple(t: Any) -> tuple[float, float]:
    t = _as_tolerance(t)
    return t.rtol, t.atol


# ------------------------------------------------------------------------------ baselines
def write_baseline(source, path: str | Path, every: int | None = None,
                   step: float | None = None, extra_attrs: Mapping[str, Any] | None = None,
                   ) -> Path:
    """Write a small golden copy of a result: down-sampled in time, gzip-compressed.

    The copy is itself a result file of the same layout (every dataset, attribute and
    metric), so ``flexrun compare BASELINE NEW`` reads it like any result. Keeping every
    ``every``-th sample keeps the kept samples exact (no resampling).

    Parameters
    ----------
    source : path or ResultFile
    path : path
        Written atomically.
    every : int, optional
        Keep every ``every``-th sample (and the last one).
    step : float, optional
        Alternatively the target spacing [s]; rounded to a whole number of samples.
    extra_attrs : mapping, optional
        More root attributes (e.g. the case name and the config file).

    Returns
    -------
    Path
    """
    import h5py

    res = _load(source)
    t = np.asarray(res.time, float)
    if every is None:
        every = 1
        if step is not None and len(t) > 1:
            every = max(1, int(round(step / float(np.median(np.diff(t))))))
    keep = np.arange(0, len(t), every)
    if len(t) and keep[-1] != len(t) - 1:
        keep = np.append(keep, len(t) - 1)
    path = Path(path)
    opts = {"compression": "gzip", "compression_opts": 9, "shuffle": True}
    with atomic_path(path) as tmp, h5py.File(tmp, "w", libver=("v108", "latest")) as f:
        for k, v in res.attrs.items():
            f.attrs[k] = v
        f.attrs["baseline_downsample"] = int(every)
        f.attrs["baseline_source_samples"] = len(t)
        f.attrs["baseline_created_utc"] = utc_timestamp()
        for k, v in (extra_attrs or {}).items():
            f.attrs[k] = v
        tds = f.create_dataset("time", data=t[keep], **opts)
        tds.attrs["units"] = "s"
        tds.make_scale("time")
        series = set(res.series_keys())
        with h5py.File(res.path, "r") as src:
            units = {k: src[k].attrs.get("units", "") for k in res.data}
        for k, v in sorted(res.data.items()):
            if k == "time":
                continue
            data = v[keep] if k in series else v
            ds = f.create_dataset(k, data=data, **(opts if np.ndim(data) else {}))
            u = units.get(k, "")
            ds.attrs["units"] = u.decode() if isinstance(u, bytes) else u
            if k in series:
                ds.dims[0].attach_scale(tds)
                ds.dims[0].label = "time"
        g = f.create_group("metrics")
        for k, v in res.metrics.items():
            g.attrs[k] = v
    return path
