"""The paper's four manipulators (docs/model.md, section 6) as named parameter presets.

Each preset is plain config data (the ``links``, ``joints`` and ``payload`` tables of a
config); a config that names a preset may override any of it.
"""

from __future__ import annotations

import json

from flexrun.errors import UnknownPreset

__all__ = ["PRESETS", "preset_data", "ALIASES"]

_TABLE1_LINK = {"length": 2.0, "rho": 0.1569, "EI": 31.75, "damping": [0.2, 0.2]}
_TABLE1_PAYLOAD = {"mass": 0.2, "inertia": 0.0}
_TABLE2_LINK = {"length": 0.5, "rho": 0.2, "EI": 1.0, "damping": [0.015, 0.02]}
_TABLE2_PAYLOAD = {"mass": 0.1, "inertia": 0.005}


def _rigid(Ir):
    return {"type": "rigid", "Ir": Ir, "G": 1.0}


def _flexible(Ir):
    return {"type": "flexible", "Ir": Ir, "G": 10.0, "ks": 100.0}


PRESETS: dict[str, dict] = {
    "I": {"links": [_TABLE1_LINK], "joints": [_rigid(0.01865)], "payload": _TABLE1_PAYLOAD},
    "II": {"links": [_TABLE1_LINK], "joints": [_flexible(0.01865)], "payload": _TABLE1_PAYLOAD},
    "III": {"links": [_TABLE2_LINK, _TABLE2_LINK], "joints": [_rigid(0.02), _rigid(0.02)],
            "payload": _TABLE2_PAYLOAD},
    "IV": {"links": [_TABLE2_LINK, _TABLE2_LINK], "joints": [_flexible(0.02), _flexible(0.02)],
           "payload": _TABLE2_PAYLOAD},
}

#: Other spellings accepted for the preset names.
ALIASES = {"1": "I", "2": "II", "3": "III", "4": "IV",
           "model1": "I", "model2": "II", "model3": "III", "model4": "IV"}


def preset_data(name: str) -> dict:
    """A fresh copy of preset ``name`` (``"I"``..``"IV"`` or an alias).

    Every table in the copy is a distinct object (links share no dict), so that changing
    one link's data never changes another's.
    """
    key = ALIASES.get(str(name).lower(), str(name).upper())
    if key not in PRESETS:
        raise UnknownPreset(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return json.loads(json.dumps(PRESETS[key]))
