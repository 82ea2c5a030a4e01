"""Loading a config: TOML text -> dict -> preset expanded underneath -> ``--set`` overrides
-> validated :class:`~flexrun.config.schema.Config`, every failure a
:class:`~flexrun.errors.ConfigError` naming the file, the line and the dotted field."""

from __future__ import annotations

import copy
import re
import stat
import tomllib
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ValidationError,
)

from flexrun.config.schema import MAX_CONFIG_BYTES, Config
from flexrun.errors import ConfigError
from flexrun.models.presets import ALIASES, PRESETS, preset_data
from flexrun.util.suggest import did_you_mean
from flexrun.util.text import CONTROL
from flexrun.util.tomlvalues import MAX_DEPTH, parse_literal, too_deep

__all__ = ["load_config", "read_config_data", "parse_config", "apply_overrides", "parse_override",
           "expand_preset"]

# ---------------------------------------------------------------------------- loading
def _deep_merge(base: Any, over: Any) -> Any:
    """``over`` on top of ``base``: tables merge by key, arrays of tables element by element.

    The result shares no mutable object with either input.
    """
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _deep_merge(base[k], v) if k in base else copy.deepcopy(v)
        return {k: copy.deepcopy(v) if k not in over else v for k, v in out.items()}
    if isinstance(base, list) and isinstance(over, list) and base and isinstance(base[0], dict):
        # element i of ``over`` updates element i of ``base``; the rest of base is kept
        n = max(len(base), len(over))
        return [_deep_merge(base[i], over[i]) if i < len(base) and i < len(over)
                else copy.deepcopy(over[i] if i < len(over) else base[i]) for i in range(n)]
    return copy.deepcopy(over)


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """Split ``a.b.0.c=value`` into its path and a TOML-literal value (bare words are strings).

    The whole override is one line: a newline or another control character in it is refused
    (TOML would read what follows a newline as another key and drop it silently).

    Raises
    ------
    ConfigError
    """
    src = f"--set {text}"
    if "=" not in text:
        raise ConfigError("expected KEY=VALUE", source=src)
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key or not re.fullmatch(r"[A-Za-z_][\w-]*(\.([\w-]+))*", key):
        raise ConfigError(f"bad key {key!r}", source=src)
    value = parse_literal(raw, source=src, field=key)
    path: list[str | int] = [int(p) if p.isdigit() else p for p in key.split(".")]
    return path, value


def _check_depth(data: Any, source: str) -> None:
    if too_deep(data):
        raise ConfigError(f"nested too deeply (more than {MAX_DEPTH} levels of tables and "
                          "arrays)", source=source)


def apply_overrides(data: dict, overrides: list[str] | tuple[str, ...]) -> dict:
    """Apply ``--set`` overrides (``dotted.path=value``) to config data, returning a copy."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node: Any = data
        src = f"--set {text}"
        for depth, part in enumerate(path):
            last = depth == len(path) - 1
            here = ".".join(map(str, path[:depth + 1]))
            if isinstance(part, int) and isinstance(node, dict):
                part = str(part)   # a table keyed by index (sparse lists: controller.design)
            if isinstance(part, int):
                if not isinstance(node, list):
                    raise ConfigError("is not an array", source=src, field=".".join(
                        map(str, path[:depth])))
                if part >= len(node):
                    raise ConfigError(f"index {part} out of range (array has {len(node)})",
                                      source=src, field=here)
                if last:
                    node[part] = value
                else:
                    node = node[part]
            else:
                if not isinstance(node, dict):
                    raise ConfigError("is not a table", source=src,
                                      field=".".join(map(str, path[:depth])))
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
    return data


def _expand_preset(data: dict, source: str) -> dict:
    preset = data.get("preset")
    if preset is None:
        return data
    try:
        base = preset_data(preset)
    except KeyError:
        raise ConfigError(f"unknown preset {preset!r}"
                          f"{did_you_mean(str(preset), [*PRESETS, *ALIASES])} (expected one "
                          f"of {', '.join(sorted(PRESETS))})", source=source,
                          field="preset") from None
    out = _deep_merge(base, data)
    out["preset"] = ALIASES.get(str(preset).lower(), str(preset).upper())
    return out


def expand_preset(data: dict, source: str = "config") -> dict:
    """Config data with its ``preset`` expanded underneath, as :func:`parse_config` does
    first (a copy; ``data`` itself without a preset). Parsing the result gives the same
    config as parsing ``data`` (the expansion of expanded data changes nothing): a sweep
    expands its base once for all its points.

    Raises
    ------
    ConfigError
        An unknown preset, naming ``source``.
    """
    return _expand_preset(data, source)


_UNION_TAG = re.compile(r"(float|int|str|bool|none|list\[.*\]|dict\[.*\]|literal\[.*\]|"
                        r"[A-Z]\w*Config)")


def _format_loc(loc: tuple) -> str:
    parts = []
    for p in loc:
        if isinstance(p, str) and (p.startswith("function-") or p in ("tagged-union",)
                                   or _UNION_TAG.fullmatch(p)):
            continue  # validator names and the members of a union are not fields
        parts.append(str(p))
    return ".".join(parts)


def _pick(errors: list[dict]) -> list[dict]:
    """One error per field: for a union, the member that got furthest (not a type mismatch)."""
    best: dict[str, dict] = {}
    for e in errors:
        field = _format_loc(e["loc"])
        if any(other.startswith(field + ".") for other in map(_format_loc,
                                                              (x["loc"] for x in errors))):
            continue  # a deeper error of the same field says more
        old = best.get(field)
        if old is None or (old["type"].endswith("_type") and not e["type"].endswith("_type")):
            best[field] = e
    return list(best.values())


_QUOTED = re.compile(r"'([^']*)'")


def _known_keys(loc: tuple) -> list[str]:
    """The keys the config table at ``loc`` (a pydantic error location) accepts."""
    model: Any = Config
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        field = model.model_fields.get(part)
        model = None if field is None else _model_in(field.annotation)
    return [] if model is None else list(model.model_fields)


def _model_in(annotation) -> Any:
    """The pydantic model inside an annotation (``X``, ``X | None``, ``list[X]``), or None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def _validation_error(err: ValidationError, source: str) -> ConfigError:
    msgs = []
    errors = _pick(err.errors())
    for e in errors[:5]:
        field = _format_loc(e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key" + did_you_mean(str(e["loc"][-1]), _known_keys(e["loc"][:-1]))
        elif e["type"] == "literal_error":
            msg += did_you_mean(str(e.get("input")),
                                _QUOTED.findall(e.get("ctx", {}).get("expected", "")))
        if "input" in e and e["type"] not in ("extra_forbidden", "missing") and not isinstance(
                e["input"], dict | list):
            got = repr(e["input"])
            msg += f" (got {got[:60] + '...' if len(got) > 60 else got})"
        msgs.append(f"{field}: {msg}" if field else msg)
    more = len(errors) - 5
    text = "; ".join(msgs) + (f"; and {more} more" if more > 0 else "")
    return ConfigError(CONTROL.sub("?", text), source=source)


def parse_config(data: dict, source: str = "config", overrides=()) -> Config:
    """Validate config data (a dict as read from TOML), with optional ``--set`` overrides.

    Parameters
    ----------
    data : dict
        The config tables, as read from TOML (a ``preset`` is expanded underneath).
    source : str
        What error messages name as the file.
    overrides : sequence of str
        ``"dotted.key=TOML literal"`` items, applied after the preset.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Naming ``source`` and the dotted field path.
    """
    _check_depth(data, source)
    data = _expand_preset(data, source)
    data = apply_overrides(data, overrides)
    if "preset" in data and any(o.split("=", 1)[0].strip() == "preset" for o in overrides):
        data = _expand_preset(data, source)
    try:
        config = Config.model_validate(data)
    except ValidationError as err:
        raise _validation_error(err, source) from None
    config._source = source
    return config


def _decode(raw: bytes, source: str) -> str:
    """Config bytes to text: UTF-8 (a BOM is allowed), anything else a readable refusal."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError("is UTF-16 text; save it as UTF-8", source=source)
    if b"\x00" in raw:
        raise ConfigError("is a binary file, not TOML text (it contains NUL bytes)",
                          source=source)
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(f"is not UTF-8 text (byte 0x{raw[exc.start]:02x}); save it as "
                          "UTF-8", source=source, line=line) from None


def read_config_data(path: str | Path) -> dict:
    """Read a TOML config file into plain data, refusing anything that is not a TOML file.

    A directory, a FIFO or device (never opened, so nothing hangs), an unreadable or
    over-large file, text that is not UTF-8, a TOML syntax error and nesting deeper than
    :data:`MAX_DEPTH` all raise a one-line :class:`ConfigError` naming the file.

    Raises
    ------
    ConfigError
    """
    path = Path(path)
    source = str(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise ConfigError(f"cannot read file: {exc.strerror or exc}", source=source) from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError("is a directory, not a config file", source=source)
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError("is not a regular file (a FIFO, socket or device); give a TOML file",
                          source=source)
    if st.st_size > MAX_CONFIG_BYTES:
        raise ConfigError(f"is {st.st_size / 2**20:.0f} MB; a config is at most "
                          f"{MAX_CONFIG_BYTES // 2**20} MB", source=source)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read file: {exc.strerror or exc}", source=source) from None
    text = _decode(raw, source)
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"nested too deeply (more than {MAX_DEPTH} levels of tables and "
                          "arrays)", source=source) from None
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"at line (\d+)", str(exc))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(exc))
        raise ConfigError(f"invalid TOML: {msg}", source=source,
                          line=int(m.group(1)) if m else None) from None
    _check_depth(data, source)
    return data


def load_config(path: str | Path, overrides=()) -> Config:
    """Read and validate a TOML config file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : sequence of str
        ``"dotted.key=TOML literal"`` items (``flexrun simulate --set``).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Naming the file, the line for TOML syntax errors, and the dotted field path.
    """
    return parse_config(read_config_data(path), source=str(path), overrides=overrides)
