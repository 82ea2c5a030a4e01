"""Ways to damage or craft a stored result file (issue 16), shared by the io and sweep tests.

Each function changes the file at ``path`` in place. :data:`DAMAGE` maps a name to the
function; every one of them makes the file not whole (the planner must recompute it).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np


def _rewrite(path: Path, edit) -> None:
    """Copy every object into a new file, letting ``edit(name, data) -> data | None`` change
    (or drop, with None) each dataset; root and metrics attributes are kept."""
    tmp = path.with_suffix(".tmp")
    with h5py.File(path, "r") as src, h5py.File(tmp, "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        names = []
        src.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        for n in names:
            data = edit(n, src[n][()])
            if data is not None:
                dst.create_dataset(n, data=data)
        g = dst.require_group("metrics")
        for k, v in src["metrics"].attrs.items():
            g.attrs[k] = v
    tmp.replace(path)


def hollow(path: Path) -> None:
    """Root attributes saying ``status = "ok"``, no datasets."""
    _rewrite(path, lambda n, d: None)


def reshaped(path: Path) -> None:
    """``states/theta`` with one column too many."""
    _rewrite(path, lambda n, d: np.hstack([d, d[:, :1]]) if n == "states/theta" else d)


def cut(path: Path) -> None:
    """Every series (time included) cut to 5 samples."""
    n_samples = None

    def edit(n, d):
        nonlocal n_samples
        if n == "time":
            n_samples = len(d)
        return d[:5] if not n.startswith("modes/") and d.ndim and len(d) > 5 else d

    _rewrite(path, edit)


def flipped(path: Path) -> None:
    """4 KB of flipped bytes in the data of ``states/q`` (or all of it if it is smaller; the
    4-byte checksum after a chunk is left alone: a Fletcher sum of complemented words is the
    complemented sum, so flipping data and checksum together would go unseen)."""
    with h5py.File(path, "r") as f:
        ds = f["states/q"]
        if ds.chunks:
            info = ds.id.get_chunk_info(0)
            offset, size = info.byte_offset, info.size
        else:
            offset, size = ds.id.get_offset(), ds.id.get_storage_size()
    n = min(4096, size - 4)
    with open(path, "r+b") as fh:
        fh.seek(offset)
        raw = bytearray(fh.read(n))
        fh.seek(offset)
        fh.write(bytes(b ^ 0xFF for b in raw))


def nan_time(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        f["time"][3] = np.nan


def backwards_time(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        f["time"][2] = f["time"][1]


def status_array(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        f.attrs["status"] = np.array([b"ok", b"ok"])


def metric_of_another_type(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        f["metrics"].attrs["energy_residual"] = np.void(b"\x01\x02\x03")


def truncated(path: Path) -> None:
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(size // 2)


def zeroed(path: Path) -> None:
    size = path.stat().st_size
    path.write_bytes(bytes(size))


def huge_declared(path: Path) -> None:
    """A dataset that declares 6e8 elements (a 4.8 GB read) in a file of a few kB more."""
    with h5py.File(path, "r+") as f:
        del f["outputs/energy/kinetic"]
        f.create_dataset("outputs/energy/kinetic", shape=(600_000_000,), dtype="f8",
                         chunks=(1 << 16,))


def deep_config(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        f.attrs["config_toml"] = "x = " + "[" * 3000 + "]" * 3000 + "\n"


def foreign(path: Path, other: Path) -> None:
    """Another run's (whole) file under this run's name."""
    shutil.copyfile(other, path)


#: Every damage that makes a file not whole (``foreign`` needs a second file).
DAMAGE = {f.__name__: f for f in (hollow, reshaped, cut, flipped, nan_time, backwards_time,
                                  status_array, metric_of_another_type, truncated, zeroed,
                                  huge_declared, deep_config)}
