"""Where a result came from: flexrun's version and commit, the config's repository, the platform.

Every result file carries these as root attributes (:func:`provenance`)::

    flexrun_version, git_commit, git_dirty          flexrun itself (commit when it runs
                                                    from a git checkout; dirty: 0 or 1)
    config_file, config_git_commit, config_git_dirty, config_git_root,
    config_git_path
                                                    the config file, and its repository when
                                                    it sits in a git work tree
    platform, python, numpy, scipy, numba, h5py     the machine and library versions

``config_git_root`` is the repository's top directory relative to the config file's
directory (``../..`` for ``experiments/paper/x.toml``): nothing that names the user's
machine; ``FLEXRUN_ABSOLUTE_PATHS=1`` in the environment records the absolute path instead.

Git is asked once per process and directory (``git rev-parse HEAD`` and ``git status
--porcelain --untracked-files=no``, 5 s timeout each); without git, or outside a work tree,
the git fields are left out.
"""

from __future__ import annotations

import functools
import os
import platform as _platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple

from flexrun.version import __version__

__all__ = ["GitState", "git_state", "flexrun_git", "provenance", "versions"]


class GitState(NamedTuple):
    """A git work tree: ``commit`` (HEAD), ``dirty`` (tracked files changed), ``root``."""

    commit: str
    dirty: bool
    root: str


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.lru_cache(maxsize=64)
def git_state(directory: str | Path) -> GitState | None:
    """Commit, dirty flag and top directory of the git work tree holding ``directory``.

    ``None`` when ``directory`` is not in a work tree or git is not available. Dirty means
    tracked files differ from the commit (untracked files do not count). Cached per
    directory for the life of the process.
    """
    d = Path(directory)
    if not d.is_dir():
        return None
    commit = _git(["rev-parse", "HEAD"], d)
    root = _git(["rev-parse", "--show-toplevel"], d)
    if not commit or not root:
        return None
    status = _git(["status", "--porcelain", "--untracked-files=no"], d)
    return GitState(commit.strip(), bool(status and status.strip()), root.strip())


def flexrun_git() -> GitState | None:
    """The git state of flexrun's own source tree (``None`` for an installed copy)."""
    return git_state(_source_dir())


@functools.cache
def _source_dir() -> Path:
    """This package's directory, resolved once (a result file asks for it every time)."""
    return Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Platform and library versions: ``platform``, ``python``, ``numpy``, ``scipy``, ...."""
    out = {"platform": _platform.platform(), "python": _platform.python_version()}
    for name in ("numpy", "scipy", "numba", "h5py"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "none"
    return out


def _root_text(root: str | Path, config_dir: Path) -> str:
    """The repository root as stored: relative to the config's directory (POSIX
    separators), or absolute when ``FLEXRUN_ABSOLUTE_PATHS=1`` asks for it."""
    if os.environ.get("FLEXRUN_ABSOLUTE_PATHS") == "1":
        return str(root)
    try:
        return Path(os.path.relpath(Path(root).resolve(), config_dir)).as_posix()
    except ValueError:          # another drive (Windows): the name alone
        return Path(root).name


def provenance(config_source: str | Path | None = None) -> dict[str, Any]:
    """The provenance attributes of a result (see the module docstring).

    Parameters
    ----------
    config_source : str or path, optional
        The config file the run came from (:attr:`flexrun.config.Config.source`; a sweep
        point's ``"FILE (sweep point i: ...)"`` counts as FILE); its repository is
        recorded when the file exists and sits in a git work tree.

    Returns
    -------
    dict
        Strings and ints (dirty flags 0/1), ready to be stored as HDF5 attributes.
    """
    out: dict[str, Any] = {"flexrun_version": __version__}
    own = flexrun_git()
    if own is not None:
        out["git_commit"] = own.commit
        out["git_dirty"] = int(own.dirty)
    if config_source:
        # a sweep point's source reads "FILE (sweep point i: ...)"
        text = str(config_source)
        path = Path(text if Path(text).is_file() else text.split(" (sweep point", 1)[0])
        if path.is_file():
            out["config_file"] = str(path)
            resolved = path.resolve()
            repo = git_state(resolved.parent)
            if repo is not None:
                out["config_git_commit"] = repo.commit
                out["config_git_dirty"] = int(repo.dirty)
                out["config_git_root"] = _root_text(repo.root, resolved.parent)
                try:
                    out["config_git_path"] = resolved.relative_to(repo.root).as_posix()
                except ValueError:
                    pass
    out.update(versions())
    return out
