"""Every kernel is compiled: the compile list is read from the ``@kernel`` / ``@interface``
marks (flexrun.models._compile), every function of a kernel module carries one, every
function that calls a kernel is marked, and in the compiled namespace each kernel is a numba
dispatcher that the interface functions and the other kernels actually call."""

import importlib.util
import sys
import textwrap
import types

import pytest

from flexrun.controllers import _kernels as controller_kernels
from flexrun.models import _compile, _jit, prescribed
from flexrun.models import _kernels as model_kernels
from flexrun.simulation import closed_loop

MODULES = {"models": (model_kernels, _jit.kernels),
           "controllers": (controller_kernels, controller_kernels.kernels),
           "closed loop": (closed_loop, closed_loop.kernels),
           "prescribed": (prescribed, prescribed.kernels)}


def _names(code: types.CodeType) -> set[str]:
    """Global names a function's code reads, nested functions and lambdas included."""
    out = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= _names(c)
    return out


def _own_functions(module):
    return {name: f for name, f in vars(module).items()
            if isinstance(f, types.FunctionType) and f.__module__ == module.__name__}


def unmarked_problems(module) -> list[str]:
    """What is wrong with the marks of a kernel module (empty when nothing is)."""
    own = _own_functions(module)
    marked = {n for n, f in own.items() if getattr(f, _compile.MARK, None)}
    problems = [f"{n} is not marked" for n in sorted(set(own) - marked)]
    for name, f in own.items():
        calls = _names(f.__code__) & marked - {name}
        if calls and name not in marked:
            problems.append(f"{name} calls {sorted(calls)} but is not marked")
    return problems


@pytest.mark.parametrize("which", list(MODULES))
def test_every_function_of_a_kernel_module_is_marked(which):
    module, _ = MODULES[which]
    assert unmarked_problems(module) == []
    kinds = {getattr(f, _compile.MARK) for f in _own_functions(module).values()}
    assert kinds <= {"kernel", "interface"}


def test_the_check_catches_an_unmarked_kernel_caller():
    mod = types.ModuleType("fake_kernels")
    exec(textwrap.dedent("""
        from flexrun.models._compile import kernel
        @kernel
        def k(x):
            return x + 1
        def caller(x):
            return k(x)
    """), vars(mod))
    assert unmarked_problems(mod) == ["caller is not marked",
                                      "caller calls ['k'] but is not marked"]


def test_compile_lists_come_from_the_marks():
    assert _jit.KERNEL_NAMES == _compile.marked(model_kernels, "kernel")
    assert _jit.INTERFACE_NAMES == _compile.marked(model_kernels, "interface")
    assert {"rhs_into", "rk4_integrate_into", "mass_bias_into", "tip_position"} <= set(
        _jit.KERNEL_NAMES)
    assert {"rhs", "rk4_integrate", "mass_bias"} <= set(_jit.INTERFACE_NAMES)
    assert set(_compile.marked(controller_kernels, "kernel")) == {
        "rest_state", "slow_control", "pd_torque", "state_feedback", "lqr_torque"}


@pytest.mark.skipif(not _jit.JIT_ENABLED, reason="numba not available")
@pytest.mark.parametrize("which", list(MODULES))
def test_every_kernel_is_a_dispatcher_and_is_what_the_others_call(which):
    from numba.core.registry import CPUDispatcher

    module, compiled = MODULES[which]
    kernels = _compile.marked(module, "kernel")
    interfaces = _compile.marked(module, "interface")
    assert set(vars(compiled)) == set(kernels) | set(interfaces)
    for name in kernels:
        assert isinstance(getattr(compiled, name), CPUDispatcher), name
    for name in kernels + interfaces:
        f = getattr(compiled, name)
        py = f.py_func if name in kernels else f
        assert py is not getattr(module, name)          # a clone bound to the compiled set
        for used in _names(py.__code__) & set(kernels):
            assert py.__globals__[used] is getattr(compiled, used), (name, used)


@pytest.mark.skipif(not _jit.JIT_ENABLED, reason="numba not available")
def test_compile_marked_binds_kernels_of_another_module(tmp_path, monkeypatch):
    """``uses``: a module's kernels call compiled kernels of another module."""
    src = tmp_path / "flexrun_fake_kernels.py"
    src.write_text(textwrap.dedent("""
        from flexrun.models._compile import interface, kernel

        @kernel
        def twice(x):
            return 2.0 * helper(x)

        @interface
        def apply(x):
            return twice(float(x))
    """))
    spec = importlib.util.spec_from_file_location("flexrun_fake_kernels", src)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "flexrun_fake_kernels", mod)
    spec.loader.exec_module(mod)
    import numba

    helper = numba.njit(lambda x: x + 1.0)
    ns = _compile.compile_marked(mod, uses={"helper": helper})
    assert ns.apply(3) == 8.0
    assert ns.twice.signatures         # compiled by the call through the interface


@pytest.mark.skipif(not _jit.JIT_ENABLED, reason="numba not available")
def test_kernels_that_use_another_file_are_named_after_its_source():
    """numba's disk cache follows only a function's own file: the closed loop's clones carry
    a hash of the model and controller kernels' and the law layout's sources in their names
    (their cache key), so an edit there cannot load stale compiled code."""
    import hashlib
    from pathlib import Path

    from flexrun.controllers import law_layout

    tag = hashlib.sha1(b"".join(Path(m.__file__).read_bytes() for m in (
        model_kernels, controller_kernels, law_layout))).hexdigest()[:10]
    assert closed_loop._TAG == tag
    for name in _compile.marked(closed_loop, "kernel"):
        assert getattr(closed_loop.kernels, name).py_func.__qualname__ == f"{name}_{tag}"
    # the interface and the modules' own kernels keep their names
    assert closed_loop.kernels.closed_loop.__qualname__ == "closed_loop"
    assert _jit.kernels.rhs_into.py_func.__qualname__ == "rhs_into"
