"""The level-set KKT solver (ocp/solver/levelkkt.c) against dense linear algebra, and the lap
solved through it against Ipopt + MUMPS."""
import numpy as np
import pytest
import scipy.sparse as sp

from winglap import progress
from winglap.ocp.solver import levelkkt

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def lib():
    path = levelkkt.library_path()
    if path is None:
        pytest.skip("no C compiler: the level-set solver cannot be built")
    return levelkkt.MA27Calls(path)


def factor_solve(lib, n, irn, icn, vals, rhs, pivtol=1e-8, la_factor=5, liw_factor=5):
    """MA27's calling sequence as Ipopt makes it (analysis, factorisation with the memory
    retries, one solve): ``(x, negative eigenvalues, flag)``."""
    an = lib.analyse(n, irn, icn, pivtol)
    assert an.flag == 0
    info, A, iw, maxfrt = lib.factorise_growing(an, vals, int(la_factor * an.la), int(liw_factor * an.liw))
    neg, flag = int(info[14]), int(info[0])
    x = np.array(rhs, float, copy=True)
    if flag == 0:
        assert lib.solve(an, A, iw, maxfrt, x) == 0
    return x, neg, flag


def kkt_chain(rng, nodes, nx, nc, closed):
    """A KKT-like matrix of a chain of nodes (closed into a ring or not): an indefinite Hessian
    block per node and constraints coupling each node to the next, its rows shuffled."""
    n = nodes * (nx + nc)
    M = np.zeros((n, n))
    for k in range(nodes):
        o = k * (nx + nc)
        H = rng.standard_normal((nx, nx))
        M[o:o + nx, o:o + nx] += H + H.T
        J = rng.standard_normal((nc, nx))
        M[o + nx:o + nx + nc, o:o + nx] = J
        M[o:o + nx, o + nx:o + nx + nc] = J.T
        k2 = (k + 1) % nodes
        if k2 == 0 and not closed:
            continue
        o2 = k2 * (nx + nc)
        J2 = rng.standard_normal((nc, nx))
        M[o + nx:o + nx + nc, o2:o2 + nx] = J2
        M[o2:o2 + nx, o + nx:o + nx + nc] = J2.T
    p = rng.permutation(n)
    return M[p][:, p]


def triplets(M, extra_diagonal=True):
    """Lower triangle in 1-based triplets, plus a second (zero) diagonal entry per row, as Ipopt
    passes the regularisation."""
    L = sp.tril(sp.coo_matrix(M)).tocoo()
    n = M.shape[0]
    irn, icn, val = L.row + 1, L.col + 1, L.data
    if extra_diagonal:
        irn, icn, val = np.r_[irn, np.arange(1, n + 1)], np.r_[icn, np.arange(1, n + 1)], np.r_[val, np.zeros(n)]
    return irn.astype(np.int32), icn.astype(np.int32), val.astype(float)


def assert_exact(lib, M, rng, pivtol=1e-3):
    """Factorise and solve ``M`` through the MA27 calls: the inertia equals the eigenvalues'
    and the residual is at rounding level for the matrix's condition."""
    irn, icn, val = triplets(M)
    b = rng.standard_normal(M.shape[0])
    x, neg, flag = factor_solve(lib, M.shape[0], irn, icn, val, b, pivtol=pivtol)
    ev = np.linalg.eigvalsh(M)
    assert flag == 0 and neg == int((ev < 0).sum())
    assert np.linalg.norm(M @ x - b) <= 1e-9 * np.linalg.norm(b) * np.abs(ev).max() / np.abs(ev).min()


@pytest.mark.parametrize("seed", range(12))
def test_inertia_and_solution_match_dense_linear_algebra(lib, seed):
    rng = np.random.default_rng(seed)
    nodes = int(rng.integers(3, 80))
    M = kkt_chain(rng, nodes, int(rng.integers(2, 7)), int(rng.integers(1, 3)), closed=seed % 3 != 0)
    irn, icn, val = triplets(M)
    b = rng.standard_normal(M.shape[0])
    x, neg, flag = factor_solve(lib, M.shape[0], irn, icn, val, b, pivtol=1e-3)
    ev = np.linalg.eigvalsh(M)
    assert np.abs(ev).min() > 1e-9 * np.abs(ev).max(), "the test matrix should be regular"
    assert flag == 0
    assert neg == int((ev < 0).sum())
    assert np.linalg.norm(M @ x - b) <= 1e-10 * np.linalg.norm(b) * np.abs(ev).max() / np.abs(ev).min()


def test_a_singular_matrix_is_reported_with_its_rank(lib):
    rng = np.random.default_rng(5)
    M = kkt_chain(rng, 30, 3, 2, closed=True)
    M[:, 7] = M[7, :] = 0.0  # one row and column entirely zero: rank n - 1
    irn, icn, val = triplets(M)
    keep = ~((irn == 8) | (icn == 8))
    _, _, flag = factor_solve(lib, M.shape[0], irn[keep], icn[keep], val[keep], np.ones(M.shape[0]))
    assert flag == 3  # MA27's "rank deficient": Ipopt then regularises


def test_too_little_memory_asks_for_more(lib):
    """A factorisation that does not fit in A says so (-4) with a size, and fits when given it."""
    rng = np.random.default_rng(2)
    M = kkt_chain(rng, 40, 5, 2, closed=True)
    irn, icn, val = triplets(M)
    b = rng.standard_normal(M.shape[0])
    x, neg, flag = factor_solve(lib, M.shape[0], irn, icn, val, b, la_factor=0.05, liw_factor=0.05)
    assert flag == 0
    assert np.linalg.norm(M @ x - b) <= 1e-8 * np.linalg.norm(b) * np.linalg.cond(M)


def test_isolated_rows_and_several_components(lib):
    """A block-diagonal matrix of two rings and a diagonal part (rows with no neighbour)."""
    rng = np.random.default_rng(9)
    A1, A2 = kkt_chain(rng, 25, 4, 2, True), kkt_chain(rng, 12, 3, 1, False)
    D = np.diag(rng.uniform(0.5, 2.0, 40) * rng.choice([-1.0, 1.0], 40))
    assert_exact(lib, sp.block_diag([A1, D, A2]).toarray(), rng)


def test_the_settings_select_it_and_mumps_stays_selectable(monkeypatch):
    from winglap.ocp.solver.settings import IpoptSettings

    if levelkkt.library_path() is None:
        pytest.skip("no C compiler")
    o = IpoptSettings().options()
    assert o["linear_solver"] == "ma27" and o["hsllib"].endswith(".so")
    assert IpoptSettings(linear_solver="mumps").options()["linear_solver"] == "mumps"
    monkeypatch.setenv("WINGLAP_LINEAR_SOLVER", "mumps")
    assert IpoptSettings().options()["linear_solver"] == "mumps"
    monkeypatch.setenv("WINGLAP_LINEAR_SOLVER", "pardiso")
    with pytest.raises(ValueError, match="WINGLAP_LINEAR_SOLVER"):
        IpoptSettings()


def _solve(track, ds, linear_solver, theta=None):
    from winglap import REAR_WING, LapOCP
    from winglap.ocp.solver.settings import IpoptSettings

    ocp = LapOCP(track, ds=ds, ipopt=IpoptSettings(linear_solver=linear_solver, race=False))
    return ocp, ocp.solve(REAR_WING.baseline if theta is None else theta)


def test_the_lap_and_its_gradient_are_mumps_ones():
    """synthetic-3100 at ds 8: the same lap time to 1e-6 s, the same multiplier gradient to 1e-6
    relative, and a warm re-solve after a design change lands on MUMPS's warm answer."""
    if levelkkt.library_path() is None:
        pytest.skip("no C compiler")
    ocp_m, rm = _solve("synthetic-3100", 8.0, "mumps")
    ocp_l, rl = _solve("synthetic-3100", 8.0, "levelkkt")
    assert abs(rl.lap_time - rm.lap_time) < 1e-6
    g_m, g_l = np.asarray(rm.dT_dtheta), np.asarray(rl.dT_dtheta)
    assert np.abs(g_l - g_m).max() <= 1e-6 * np.abs(g_m).max()
    theta = dict(flap1_deg=float(dict(zip(ocp_m.space.names, ocp_m.space.baseline))["flap1_deg"]) + 1.0)
    wm, wl = ocp_m.solve(theta, warm=True), ocp_l.solve(theta, warm=True)
    assert abs(wl.lap_time - wm.lap_time) < 1e-6


MONZA_PATH = ("on Monza Ipopt's iterates with the two linear solvers agree to 8 digits up to "
              "iteration 42 and then part by rounding: MUMPS takes 162 iterations to 83.833610 s, "
              "the level-set solver 107 to a neighbouring local optimum 5.2 ms slower (docs/solver_candidates.md)")


def _same(rm, rl):
    assert abs(rl.lap_time - rm.lap_time) < 1e-6
    g_m, g_l = np.asarray(rm.dT_dtheta), np.asarray(rl.dT_dtheta)
    assert np.abs(g_l - g_m).max() <= 1e-6 * np.abs(g_m).max()


@pytest.mark.slow
@pytest.mark.parametrize("track,ds", [
    ("synthetic-3100", 2.0), ("Catalunya", 2.5),
    pytest.param("Monza", 2.5, marks=pytest.mark.xfail(reason=MONZA_PATH, strict=False))])
def test_the_same_laps_on_three_tracks(track, ds, shared_tracks):
    """Cold, one process: lap times equal to 1e-6 s and gradients to 1e-6 relative."""
    if levelkkt.library_path() is None:
        pytest.skip("no C compiler")
    if track != "synthetic-3100":
        track = str(shared_tracks / f"{track}.csv")
    _, rm = _solve(track, ds, "mumps")
    _, rl = _solve(track, ds, "levelkkt")
    _same(rm, rl)


@pytest.mark.slow
def test_monzas_mumps_optimum_is_the_level_set_solvers_too(shared_tracks):
    """Warm re-solves from MUMPS's optimum on Monza, one with each linear solver, stay on it:
    the same lap to 1e-6 s and the same gradient (the project's own KKT solve at the solution)
    to 1e-6 relative."""
    from winglap import REAR_WING, LapOCP
    from winglap.ocp.solver.settings import IpoptSettings, Warm

    if levelkkt.library_path() is None:
        pytest.skip("no C compiler")
    track = str(shared_tracks / "Monza.csv")
    ocp_m, rm = _solve(track, 2.5, "mumps")
    last = ocp_m.last_solution
    warm = Warm(last.x, last.lam_x, last.lam_g, last.p)
    runs = []
    for name in ("mumps", "levelkkt"):
        ocp = LapOCP(track, ds=2.5, ipopt=IpoptSettings(linear_solver=name, race=False))
        runs.append(ocp.solve(REAR_WING.baseline, warm=warm))
    assert abs(runs[0].lap_time - rm.lap_time) < 1e-6
    _same(*runs)



def test_dense_rows_as_in_the_simultaneous_nlp(lib):
    """A ring with a few variables coupled to every node (the design of the lap-and-design NLP):
    they are carried as a border, and the factorisation stays exact."""
    rng = np.random.default_rng(4)
    R = kkt_chain(rng, 60, 4, 2, True)
    n0, nd = R.shape[0], 5
    M = np.zeros((n0 + nd, n0 + nd))
    M[:n0, :n0] = R
    C_ = rng.standard_normal((nd, n0)) * (rng.uniform(size=(nd, n0)) < 0.6)
    M[n0:, :n0], M[:n0, n0:] = C_, C_.T
    H = rng.standard_normal((nd, nd))
    M[n0:, n0:] = H + H.T
    assert_exact(lib, M, rng)


def test_a_zero_matrix_is_singular_at_once(lib):
    """All values zero (the gradient's test of a declined factorisation does this): reported
    singular in the first block, not after every row has been delayed into one dense block
    (which took minutes at this size)."""
    rng = np.random.default_rng(1)
    M = kkt_chain(rng, 400, 5, 2, True)
    irn, icn, val = triplets(M)
    _, _, flag = factor_solve(lib, M.shape[0], irn, icn, np.zeros_like(val), np.ones(M.shape[0]))
    assert flag == 3


def test_a_strict_pivot_threshold_still_solves(lib):
    """Threshold 0.5 (most pivots fail the test and are delayed): the piled-up delays are
    eliminated by Bunch-Kaufman, and the solution and inertia stay exact."""
    rng = np.random.default_rng(11)
    assert_exact(lib, kkt_chain(rng, 120, 5, 2, True), rng, pivtol=0.5)


def test_repeated_factorisations_reuse_the_kept_buckets(lib):
    """Ipopt factorises new values of one pattern into the same workspace: the buckets kept in
    IW from the first factorisation must give the second matrix's solution, not the first's."""
    rng = np.random.default_rng(6)
    M1 = kkt_chain(rng, 50, 4, 2, True)
    M2 = M1.copy()
    M2[np.nonzero(M1)] = rng.standard_normal(np.count_nonzero(M1))
    M2 = (M2 + M2.T) / 2
    n = M1.shape[0]
    irn, icn, v1 = triplets(M1)
    _, _, v2 = triplets(M2)
    assert len(v1) == len(v2)
    an = lib.analyse(n, irn, icn, 1e-3)
    A, iw = np.zeros(5 * an.la), np.zeros(5 * an.liw, np.int32)  # one workspace for both, as in Ipopt
    for M, v in ((M1, v1), (M2, v2), (M1, v1)):
        A[:len(v)] = v
        info, maxfrt = lib.factorise(an, A, iw)
        assert info[0] == 0 and info[14] == int((np.linalg.eigvalsh(M) < 0).sum())
        b = rng.standard_normal(n)
        x = b.copy()
        assert lib.solve(an, A, iw, maxfrt, x) == 0
        assert np.linalg.norm(M @ x - b) <= 1e-9 * np.linalg.norm(b) * np.linalg.cond(M)



def test_without_a_compiler_the_solves_use_mumps_and_say_so(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("WINGLAP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(levelkkt, "_state", {})
    monkeypatch.setattr(progress, "_warned", set())
    assert levelkkt.ipopt_linear_options("levelkkt") == {"linear_solver": "mumps"}
    assert levelkkt.ipopt_linear_options("levelkkt") == {"linear_solver": "mumps"}
    err = capsys.readouterr().err
    assert err.count("solved by MUMPS") == 1 and "no-such-compiler" in err
