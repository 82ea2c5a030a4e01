"""The plugin registry: names, classes, entry points; a plugin model runs end to end."""

from importlib.metadata import EntryPoint

import numpy as np
import pytest

from flexrun.config import parse_config
from flexrun.errors import ConfigError
from flexrun.models.chain_model import ChainModel
from flexrun.registry import Registry, UnknownPlugin, model_registry
from flexrun.runner import simulate


class StiffChain(ChainModel):
    """A test plugin: the chain with every EI multiplied by 100."""

    name = "stiff-chain"

    @classmethod
    def from_data(cls, data):
        data = dict(data, links=[dict(lk, EI=lk["EI"] * 100) for lk in data["links"]])
        return super().from_data(data)


def test_register_get_and_accept_class():
    reg = Registry("flexrun.test", "thing")
    reg.register("a", int)

    @reg.register("b")
    class B:
        pass

    assert reg.get("a") is int and reg.get("b") is B
    assert reg.get(float) is float  # a class is accepted as is
    assert reg.names() == ["a", "b"]
    with pytest.raises(UnknownPlugin, match="registered: a, b"):
        reg.get("c")


def test_entry_point_is_loaded_lazily(monkeypatch):
    ep = EntryPoint("json-decoder", "json:JSONDecoder", "flexrun.test")
    monkeypatch.setattr("flexrun.registry.entry_points",
                        lambda group: [ep] if group == "flexrun.test" else [])
    reg = Registry("flexrun.test", "thing")
    import json

    assert "json-decoder" in reg.names()
    assert reg.get("json-decoder") is json.JSONDecoder
    assert ("json-decoder", "json:JSONDecoder") in reg.items()


def test_plugin_model_found_by_name_and_simulates():
    model_registry.register("stiff-chain", StiffChain, source="tests")
    try:
        base = {"preset": "III", "input": {"type": "bang-bang", "amplitude": 0.2},
                "solver": {"t_end": 0.5, "dt": 1e-4, "output_dt": 1e-3}}
        a = simulate(parse_config(base))
        b = simulate(parse_config(dict(base, model="stiff-chain")))
        assert a.ok and b.ok
        wa = np.abs(a.data["outputs/tip_deflection"]).max()
        wb = np.abs(b.data["outputs/tip_deflection"]).max()
        assert wb < wa / 20  # 100 times stiffer links deflect far less
        np.testing.assert_allclose(b.modes["omega"], a.modes["omega"] * 10, rtol=1e-9)
    finally:
        model_registry._entries.pop("stiff-chain")


def test_unknown_model_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown model 'nope'"):
        simulate(parse_config({"preset": "I", "model": "nope", "solver": {"t_end": 0.01}}))
