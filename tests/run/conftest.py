"""Fixtures of the runner's tests."""

from __future__ import annotations

import pytest

import flexrun.run.build as build


@pytest.fixture
def empty_models(monkeypatch):
    """The process's model caches empty (built, held, their memos) for one test."""
    monkeypatch.setattr(build, "_MODELS", {})
    monkeypatch.setattr(build, "_HELD", {})
    monkeypatch.setattr(build, "_MEMOS", {})
    monkeypatch.setattr(build, "_held", {"holder": None, "bytes": 0})
