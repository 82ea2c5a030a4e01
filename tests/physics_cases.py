"""Chains shared by the physics tests: the paper's four models and chains it never built."""

from __future__ import annotations

import numpy as np

from flexrun.models.chain import Chain, ChainParams, Joint, Link, Payload
from flexrun.models.chain_model import params_from_data
from flexrun.models.presets import preset_data


def preset_chain(name: str, n_modes: int = 2, basis: str = "paper", **changes) -> Chain:
    data = preset_data(name)
    data.update(n_modes=n_modes, basis=basis, **changes)
    return Chain(params_from_data(data))


def three_link_mixed(n_modes: int = 3, damping: bool = True) -> Chain:
    d = (0.015, 0.02) if damping else (0.0,)
    links = (Link(0.5, 0.2, 1.0, d), Link(0.4, 0.2, 1.0, d), Link(0.3, 0.2, 0.8, d))
    joints = (Joint(True, 0.02, 10.0, 100.0), Joint(False, 0.01, 1.0, 0.0, hub_mass=0.05),
              Joint(True, 0.005, 10.0, 50.0, hub_mass=0.05))
    return Chain(ChainParams(links, joints, Payload(0.05, 0.001), n_modes=n_modes))


PAPER = ("I", "II", "III", "IV")


def random_state(chain: Chain, seed: int = 0, scale: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Q = rng.normal(size=chain.n_dof) * scale
    Q[chain.n_flex + chain.n:] *= 0.1  # modal coordinates stay small
    Qd = rng.normal(size=chain.n_dof)
    return Q, Qd
