"""Benchmarks and the sympy yardstick (:mod:`benchmarks.sympy_baseline`).

A package so that the tests (``tests/models/test_sympy_physics.py``) and the benchmark
scripts import the yardstick the same way, ``from benchmarks import sympy_baseline``; the
repository root is on pytest's ``pythonpath`` (pyproject.toml). Not part of the installed
flexrun package; sympy comes with the ``dev`` extra.
"""
