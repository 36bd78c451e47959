"""The lap NLP's node functions compiled to C (winglap.ocp.nlp.node_code): the same numbers as
CasADi's virtual machine to the bit, the cache, and the virtual machine where no compiler works."""
import os
import shutil

import numpy as np
import pytest

from winglap import progress
from winglap.ocp.nlp import node_code
from winglap.ocp.nlp.derivatives import nlp_derivative_builder
from winglap.ocp.solver.lap import IpoptSettings, LapOCP

from derivative_sets import assert_same_bits, probes


needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None,
                              reason="needs the system C compiler ($CC, default gcc)")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WINGLAP_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("WINGLAP_NODE_CODE", raising=False)
    monkeypatch.setattr(node_code, "_loaded", {})
    monkeypatch.setattr(progress, "_warned", set())
    return tmp_path / "nodes"


def _is_compiled(d: dict) -> bool:
    """Whether a derivative set calls a compiled library (an external) anywhere in its graph."""
    return "winglap_nodes" in str(d["hess_lag"].find_functions()) or any(
        f.is_a("External") for f in d["hess_lag"].find_functions())


@needs_cc
def test_compiled_node_functions_equal_the_virtual_machine_bit_for_bit(s3100, cache):
    ocp = LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(threads=1))
    build = nlp_derivative_builder(ocp.tr, ocp.car)
    vm, comp, comp2 = build(1, "vm"), build(1, "compiled"), build(2, "compiled")
    assert _is_compiled(comp) and not _is_compiled(vm)
    assert len(list(cache.glob("libwinglap_nodes_*.so"))) == 1
    assert_same_bits(vm, [comp, comp2], probes(ocp, 3))


@needs_cc
def test_a_solve_is_the_same_compiled_or_not(s3100, cache, monkeypatch):
    runs = {}
    for mode in ("vm", "compiled"):
        monkeypatch.setenv("WINGLAP_NODE_CODE", mode)
        ocp = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(race=False))
        assert _is_compiled(ocp.evaluators.threaded) == (mode == "compiled")
        assert not _is_compiled(ocp.evaluators.casadi_derivatives)  # the C export's set stays CasADi's
        r = ocp.solve()
        th = ocp.space.baseline.copy()
        th[0] += 0.002
        runs[mode] = (r, ocp.solve(th, warm=True))
    (a0, a1), (b0, b1) = runs["vm"], runs["compiled"]
    assert (a0.lap_time, a0.iterations, a1.lap_time, a1.iterations) == (b0.lap_time, b0.iterations,
                                                                        b1.lap_time, b1.iterations)
    np.testing.assert_array_equal(a0.dT_dtheta, b0.dT_dtheta)


@needs_cc
def test_the_cache_is_reused_without_the_compiler(s3100, cache, monkeypatch, capsys):
    ocp = LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(threads=1))
    assert _is_compiled(nlp_derivative_builder(ocp.tr, ocp.car)(1, "compiled"))
    monkeypatch.setattr(node_code, "_loaded", {})  # as a new process would
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert _is_compiled(nlp_derivative_builder(ocp.tr, ocp.car)(1, "compiled"))  # from the cache
    assert capsys.readouterr().err == ""


def test_without_a_compiler_the_virtual_machine_evaluates_and_says_so_once(s3100, cache, monkeypatch, capsys):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    ocp = LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(race=False))
    assert not _is_compiled(ocp.evaluators.threaded)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "virtual machine" in err and "/nonexistent/cc" in err
    LapOCP(s3100, ds=12.0, ipopt=IpoptSettings(race=False))  # another grid: no second note
    assert capsys.readouterr().err == ""
    assert ocp.solve().status == "Solve_Succeeded"


def test_a_bad_mode_is_refused(monkeypatch):
    monkeypatch.setenv("WINGLAP_NODE_CODE", "jit")
    with pytest.raises(ValueError, match="WINGLAP_NODE_CODE='jit'"):
        node_code.node_code_mode()


@needs_cc
def test_the_c_export_does_not_call_the_compiled_node_functions(s3100, cache, tmp_path):
    from winglap.ocp.export_c import export_c

    export_c(tmp_path / "c", s3100, ds=10.0, models=("seed-incar",))
    assert list(cache.glob("libwinglap_nodes_*.so"))  # the solve's node functions were compiled
    code = "".join(p.read_text() for p in (tmp_path / "c").glob("*.c"))
    assert "node_hess" in code and "wln_" not in code  # the export carries its own, not the library's


@needs_cc
def test_the_simultaneous_nlp_compiled_equals_the_virtual_machine_bit_for_bit(s3100, cache):
    free = LapOCP(s3100, ds=10.0, free_design=True, ipopt=IpoptSettings(threads=1))
    build = nlp_derivative_builder(free.tr, free.car)
    vm, comp = build(1, "vm"), build(2, "compiled")
    assert _is_compiled(comp) and not _is_compiled(vm)
    assert_same_bits(vm, [comp], probes(free, 4), "free design ")
