"""Issue 25, the store: no command loses data, follows a link out of the store, hangs on a
file, or trusts a forged result (CLI in-process; real tmpfs mounts for read-only and full).
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import signal
import subprocess
from pathlib import Path

import h5py
import pytest

from flexrun.config import parse_config, run_id
from flexrun.errors import StoreError
from flexrun.io.store import Store, open_result
from flexrun.sweeps import LocalPool, build_sweep, run_sweep
from flexrun.util.tomlvalues import parse_stored_config
from tests.config_cases import run as invoke
from tests.sweep_cases import tiny_sweep

DATA = tiny_sweep("harden", {"payload.mass": "0.0, 0.2, 0.4"}, duration=0.1)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("harden") / "st"
    sweep = build_sweep(DATA, "a.toml", sweep_id="a")
    run_sweep(sweep, root, LocalPool(1, start_method="fork"))
    return root, sweep


@pytest.fixture
def store(built, tmp_path):
    root, sweep = built
    shutil.copytree(root, tmp_path / "st")
    return tmp_path / "st", [p.run_id for p in sweep.points]


def points(root: Path) -> list[dict]:
    return json.loads((root / "sweeps" / "a.json").read_text())["points"]


def one_line_error(out, *words) -> None:
    assert out.exit_code == 2, out.output
    assert "Traceback" not in out.output and out.exception is None or isinstance(
        out.exception, SystemExit), out.output
    lines = [x for x in out.output.splitlines() if x.startswith("error:")]
    assert len(lines) == 1, out.output
    for w in words:
        assert w in lines[0], out.output


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging for ever) when the body takes longer."""
    def boom(*_):
        raise TimeoutError(f"hung for {seconds} s")
    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@contextlib.contextmanager
def tmpfs(path: Path, size: str = "1m"):
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                   check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


# ------------------------------------------------------------------ W1, W2, W3
@pytest.mark.parametrize("where", ["", "   "])
def test_rm_with_an_empty_where_removes_nothing(store, where):
    root, ids = store
    out = invoke("runs", "rm", "--where", where, "--store", root)
    one_line_error(out, "--where", "empty filter")
    assert all((root / f"{r}.h5").is_file() for r in ids)


def test_rm_of_a_path_outside_the_store_selects_nothing(store, tmp_path):
    root, ids = store
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(root / f"{ids[0]}.h5", outside / f"{ids[0]}.h5")
    for arg in (outside / f"{ids[0]}.h5", outside / ids[0], f"{root}/../outside/{ids[0]}"):
        out = invoke("runs", "rm", arg, "--store", root)
        one_line_error(out, "no run")
    assert (root / f"{ids[0]}.h5").is_file() and (outside / f"{ids[0]}.h5").is_file()
    out = invoke("runs", "rm", root / f"{ids[0]}.h5", "--store", root)  # a path in the store
    assert out.exit_code == 0, out.output
    assert not (root / f"{ids[0]}.h5").exists()


def test_rm_of_an_id_whose_file_is_a_directory(store):
    root, ids = store
    (root / f"{ids[0]}.h5").unlink()
    (root / f"{ids[0]}.h5").mkdir()
    out = invoke("runs", "rm", ids[0], "--store", root)
    one_line_error(out, "no run")
    assert (root / f"{ids[0]}.h5").is_dir()


# ------------------------------------------------------------------ W4
def test_rm_is_refused_while_a_sweep_runs(store):
    root, ids = store
    with Store(root).sweep_lock("a"):  # what a running sweep holds
        for args in ((ids[0],), ("--sweep", "a"), ("--where", "payload.mass > 0.1")):
            out = invoke("runs", "rm", *args, "--store", root)
            one_line_error(out, "a sweep is running", "(a)", "nothing was changed")
        out = invoke("runs", "rm", ids[0], "--store", root, "--dry-run")
        assert out.exit_code == 0, out.output  # a dry run only reads
    assert all((root / f"{r}.h5").is_file() for r in ids)
    assert [p["status"] for p in points(root)] == ["ok"] * 3


def test_a_sweep_planned_before_a_removal_refuses_to_run(store):
    root, ids = store
    st = Store(root)
    st.load_manifest("a")  # what run_sweep reads before it plans
    assert invoke("runs", "rm", ids[1], "--store", root).exit_code == 0
    with pytest.raises(StoreError, match="removed .* while sweep 'a' was planned"):
        with st.sweep_lock("a"):
            pass
    with Store(root).sweep_lock("a"):  # planned afresh: it runs
        pass


def test_rm_sweep_then_the_sweep_recomputes_exactly_what_went(store):
    root, ids = store
    assert invoke("runs", "rm", ids[0], "--store", root).exit_code == 0
    assert points(root)[0]["status"] == "pending" and "metrics" not in points(root)[0]
    report = run_sweep(build_sweep(DATA, "a.toml", sweep_id="a"), root,
                       LocalPool(1, start_method="fork"))
    assert report.count("run") == 1 and report.count("cached") == 2
    assert [p["status"] for p in points(root)] == ["ok"] * 3


# ------------------------------------------------------------------ W10, W11, W14, W15, W13
def test_gc_does_not_follow_a_symlinked_lock_folder(store, tmp_path):
    root, ids = store
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    victim = outside / f"run-{ids[0]}.lock"  # looks like an orphaned lock of old versions
    victim.write_text("keep me")
    shutil.rmtree(root / ".locks")
    (root / ".locks").symlink_to(outside)
    for args in ((), ("--dry-run",)):
        out = invoke("runs", "gc", "--store", root, *args)
        one_line_error(out, "symbolic link")
    assert victim.read_text() == "keep me"


def damage(path: Path) -> None:
    """Change bytes of the first stored chunk of ``states/theta`` (a byte in the middle of
    the file may be unused space of an HDF5 index node, which damages nothing)."""
    with h5py.File(path, "r") as f:
        info = f["states/theta"].id.get_chunk_info(0)
    data = bytearray(path.read_bytes())
    for i in range(info.byte_offset, info.byte_offset + min(info.size - 4, 16)):
        # the data bytes, not the stored checksum after them; not 0x00 <-> 0xff, which
        # fletcher32 (sums modulo 65535) cannot see
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))


def test_repair_does_not_follow_a_symlinked_damaged_folder(store, tmp_path):
    root, ids = store
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (root / ".damaged").symlink_to(outside)
    damage(root / f"{ids[0]}.h5")
    out = invoke("runs", "verify", "--store", root, "--repair")
    one_line_error(out, "symbolic link")
    assert list(outside.iterdir()) == [] and (root / f"{ids[0]}.h5").is_file()
    assert points(root)[0]["status"] == "ok"


def test_a_second_repair_keeps_the_first_quarantined_copy(store):
    root, ids = store
    good = (root / f"{ids[0]}.h5").read_bytes()
    damage(root / f"{ids[0]}.h5")
    first = (root / f"{ids[0]}.h5").read_bytes()
    assert invoke("runs", "verify", "--store", root, "--repair").exit_code == 0
    (root / f"{ids[0]}.h5").write_bytes(good[:1000])  # bad again: cut short
    out = invoke("runs", "verify", "--store", root, "--repair")
    assert out.exit_code == 0, out.output
    kept = sorted(p.name for p in (root / ".damaged").iterdir())
    assert kept == [f"{ids[0]}.1.h5", f"{ids[0]}.h5"]
    assert (root / ".damaged" / f"{ids[0]}.h5").read_bytes() == first
    pt = points(root)[0]
    assert pt["status"] == "pending" and "metrics" not in pt
    assert json.loads((root / "sweeps" / "a.json").read_text())["state"] != "complete"


def test_repair_moves_a_bad_file_whatever_its_name(store):
    root, _ = store
    (root / "$x.h5").write_bytes(b"not hdf5")
    out = invoke("runs", "verify", "--store", root, "--repair")
    assert out.exit_code == 0, out.output
    assert "BAD  $x.h5" in out.output and (root / ".damaged" / "$x.h5").is_file()
    assert not (root / "$x.h5").exists()


def test_verify_of_a_store_that_does_not_exist(tmp_path):
    out = invoke("runs", "verify", "--store", tmp_path / "nope")
    one_line_error(out, "no such store directory")
    assert not (tmp_path / "nope").exists()


# ------------------------------------------------------------------ W12
def _set_attr(path: Path, key: str, value: str) -> None:
    with h5py.File(path, "r+") as f:
        f.attrs[key] = value


def test_a_forged_config_or_run_id_is_not_trusted(store):
    root, ids = store
    p0, p1 = root / f"{ids[0]}.h5", root / f"{ids[1]}.h5"
    with h5py.File(p0, "r") as f:
        text = f.attrs["config_toml"]
        text = text.decode() if isinstance(text, bytes) else text
    assert "mass = 0.0" in text
    _set_attr(p0, "config_toml", text.replace("mass = 0.0", "mass = 0.45"))  # run id kept
    os.replace(p1, root / f"{'f' * 16}.h5")  # a file renamed to another run id
    _set_attr(root / f"{'f' * 16}.h5", "run_id", "f" * 16)
    out = invoke("runs", "verify", "--store", root)
    assert out.exit_code == 1, out.output
    assert f"BAD  {ids[0]}.h5: its stored config hashes to run id" in out.output
    assert f"BAD  {'f' * 16}.h5: its stored config hashes to run id {ids[1]}" in out.output
    st = Store(root)
    assert st.status(ids[0]).state == "unreadable"  # the planner recomputes it
    report = run_sweep(build_sweep(DATA, "a.toml", sweep_id="a"), root,
                       LocalPool(1, start_method="fork"))
    assert report.count("run") == 2  # the forged point and the one whose file was moved
    assert st.status(ids[0]).ok and st.status(ids[1]).ok


# ------------------------------------------------------------------ W6
def test_a_fifo_named_like_a_result_blocks_nothing(store):
    root, ids = store
    fifo = root / f"{ids[0]}.h5"
    fifo.unlink()
    os.mkfifo(fifo)
    with deadline(60):
        out = invoke("runs", "ls", "--store", root)
        assert out.exit_code == 0 and "not a regular file (a FIFO)" in out.output, out.output
        out = invoke("runs", "verify", "--store", root)
        assert out.exit_code == 1 and f"BAD  {ids[0]}.h5: not a regular file" in out.output
        out = invoke("info", root)
        assert out.exit_code == 0 and ids[1] in out.output, out.output
        one_line_error(invoke("info", fifo), "not a regular file")
        with pytest.raises(StoreError, match="not a regular file"):
            open_result(fifo)
        assert Store(root).status(ids[0]).state == "unreadable"
        report = run_sweep(build_sweep(DATA, "a.toml", sweep_id="a"), root,
                           LocalPool(1, start_method="fork"))
    assert report.count("run") == 1 and fifo.is_file()


# ------------------------------------------------------------------ W7
def craft_huge(src: Path, n: int) -> Path:
    """A copy of ``src`` whose stored config implies ``n`` samples and whose datasets
    declare them (chunked, never written: the file stays small), named and stamped with
    the run id of that config (so that only its size gives it away). Returns its path."""
    with h5py.File(src, "r") as f:
        attrs = dict(f.attrs)
        sets = {}

        def collect(k, o):  # returns None: visititems stops at any other value
            if isinstance(o, h5py.Dataset):
                sets[k] = o

        f.visititems(collect)
        shapes = {k: (o.shape, o.dtype) for k, o in sets.items()}
        n0 = f["time"].shape[0]
    text = attrs["config_toml"]
    text = text.decode() if isinstance(text, bytes) else text
    attrs["config_toml"] = text.replace("t_end = 0.02", f"t_end = {0.01 * (n - 1)!r}")
    rid = run_id(parse_config(parse_stored_config(attrs["config_toml"], where="crafted")))
    attrs["run_id"] = rid
    dst = src.parent / f"{rid}.h5"
    with h5py.File(dst, "w") as g:
        for k, v in attrs.items():
            g.attrs[k] = v
        for k, (shape, dtype) in shapes.items():
            if dtype.kind not in "fiu":
                continue
            new = (n, *shape[1:]) if shape and shape[0] == n0 else shape
            g.create_dataset(k, shape=new, dtype=dtype, chunks=True if new else None,
                             fletcher32=bool(new))
        g.require_group("metrics")
    return dst


def test_a_crafted_file_declaring_1e8_samples_allocates_nothing(store):
    root, ids = store
    crafted = craft_huge(root / f"{ids[1]}.h5", 10**8)
    rid = crafted.stem
    assert crafted.stat().st_size < 2_000_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = invoke("runs", "verify", "--store", root)
    assert f"BAD  {rid}.h5: declares" in out.output, out.output
    out = invoke("runs", "ls", "--store", root)
    assert out.exit_code == 0 and "declares" in out.output
    one_line_error(invoke("info", crafted), "declares")
    with pytest.raises(StoreError, match="declares"):
        open_result(crafted)
    assert Store(root).status(rid).state == "unreadable"
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 300


# ------------------------------------------------------------------ W9
@pytest.fixture
def read_only_store(store, tmp_path):
    root, ids = store
    mnt = tmp_path / "ro"
    with tmpfs(mnt, "8m"):
        shutil.copytree(root, mnt / "st")
        shutil.rmtree(mnt / "st" / ".locks")  # a store copied without its lock files
        (mnt / "st" / ".index.json").unlink(missing_ok=True)
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)
        yield mnt / "st", ids


def test_a_read_only_store_reads_without_a_lock_and_refuses_writes_in_one_line(
        read_only_store, tmp_path):
    root, ids = read_only_store
    cfg = tmp_path / "c.toml"
    cfg.write_text('preset = "III"\n[input]\ntype = "bang-bang"\namplitude = 0.2\n'
                   'duration = 0.1\n[payload]\nmass = 0.0\n'
                   '[solver]\nt_end = 0.02\noutput_dt = 0.01\n')
    sweep_cfg = tmp_path / "s.toml"
    sweep_cfg.write_text(
        'name = "harden"\npreset = "III"\n[input]\ntype = "bang-bang"\namplitude = 0.2\n'
        'duration = 0.1\n[solver]\nt_end = 0.02\noutput_dt = 0.01\n'
        '[sweep.params]\n"payload.mass" = "0.0, 0.2, 0.4"\n')
    for args in (("runs", "ls"), ("runs", "show", ids[0]), ("runs", "show", "a"),
                 ("runs", "verify"), ("runs", "gc", "--dry-run"),
                 ("runs", "rm", ids[0], "--dry-run"), ("runs", "export")):
        out = invoke(*args, "--store", root)
        assert out.exit_code == 0, (args, out.output)
    assert invoke("info", root).exit_code == 0
    # cached: the run is in the store already, nothing to write
    out = invoke("simulate", cfg, "--store", root)
    assert out.exit_code == 0 and "cached" in out.output, out.output
    for args in (("simulate", cfg, "--force"), ("simulate", cfg, "--set", "payload.mass=0.3"),
                 ("runs", "rm", ids[0]), ("runs", "rm", "--sweep", "a"), ("runs", "gc"),
                 ("sweep", sweep_cfg, "--sweep-id", "a"),
                 ("sweep", sweep_cfg, "--sweep-id", "b")):
        out = invoke(*args, "--store", root)
        one_line_error(out, "Read-only file system")
    assert not (root / ".locks").exists()
    assert all((root / f"{r}.h5").is_file() for r in ids)


# ------------------------------------------------------------------ W25
def test_repair_on_a_full_disk_keeps_the_manifest_true(store, tmp_path):
    root, ids = store
    mnt = tmp_path / "full"
    with tmpfs(mnt, "1m"):
        st_root = mnt / "st"
        shutil.copytree(root, st_root, ignore=shutil.ignore_patterns(f"{ids[2]}.h5"))
        damage(st_root / f"{ids[0]}.h5")
        with contextlib.suppress(OSError):  # fill the disk
            with open(mnt / "fill", "wb") as fh:
                while True:
                    fh.write(b"\0" * 65536)
                    fh.flush()
        out = invoke("runs", "verify", "--store", st_root, "--repair")
        one_line_error(out, "No space left on device")
        pts = points(st_root)
        # the manifest was not rewritten, so the bad file was not moved either
        assert pts[0]["status"] == "ok" and (st_root / f"{ids[0]}.h5").is_file()
        assert not (st_root / ".damaged").exists() or not any((st_root / ".damaged").iterdir())
        (mnt / "fill").unlink()
        out = invoke("runs", "verify", "--store", st_root, "--repair")
        assert out.exit_code == 0, out.output
        assert points(st_root)[0]["status"] == "pending"
        assert (st_root / ".damaged" / f"{ids[0]}.h5").is_file()


# ------------------------------------------------------------------ W16
def test_names_over_255_bytes_are_one_line(store):
    root, _ = store
    long = "a" * 300
    for args in (("info", long), ("runs", "show", long), ("runs", "rm", long),
                 ("report", long), ("animate", long), ("compare", long, long),
                 ("info", f"{long}.h5")):
        out = invoke(*args, "--store", root)
        one_line_error(out)
    with pytest.raises(StoreError):
        open_result(long, store=root)
    with pytest.raises(StoreError):
        open_result(f"{long}.h5")


def test_fifo_never_opened_as_a_lock_or_index(store):
    """A FIFO as the index or a manifest blocks no reader either."""
    root, _ = store
    (root / ".index.json").unlink(missing_ok=True)
    os.mkfifo(root / ".index.json")
    with deadline(60):
        out = invoke("runs", "ls", "--store", root)
    assert out.exit_code == 0, out.output
