"""The sparse back ends of crosslift.core.linsolve give one solution (to round-off) on the kinds
of system the pipeline factors; symbolic reuse and the CROSSLIFT_SOLVER override."""

import numpy as np
import pytest
import scipy.sparse as sp

from crosslift.core import linsolve
from crosslift.core.linsolve import HermitianSolver, available_backends, resolve_backend


def connection_laplacian(n: int, seed: int) -> sp.csr_matrix:
    """A ring-of-rings connection Laplacian (unit-modulus transports) plus a small mass: the
    structure of the power-field system (Hermitian positive definite, complex off-diagonals)."""
    rng = np.random.default_rng(seed)
    side = int(np.sqrt(n))
    idx = np.arange(side * side).reshape(side, side)
    i = np.r_[idx[:, :-1].ravel(), idx[:-1, :].ravel()]
    j = np.r_[idx[:, 1:].ravel(), idx[1:, :].ravel()]
    t = np.exp(1j * rng.uniform(0, 2 * np.pi, len(i)))
    w = rng.uniform(0.5, 2.0, len(i))
    off = sp.csr_matrix((-w * t, (i, j)), shape=(side**2, side**2))
    deg = np.bincount(i, w, side**2) + np.bincount(j, w, side**2)
    return (off + off.conj().T + sp.diags(deg + 1e-3)).tocsr()


@pytest.mark.parametrize("real", [False, True])
def test_every_backend_gives_the_same_solution(real):
    A = connection_laplacian(900, 2)
    if real:
        A = (abs(A.real) * -1 + sp.diags(2 * abs(A.real).diagonal())).tocsr()  # a Poisson-like M-matrix
    rng = np.random.default_rng(3)
    b = rng.normal(size=(A.shape[0], 3)) + (0 if real else 1j * rng.normal(size=(A.shape[0], 3)))
    ref = None
    for backend in available_backends():
        x = HermitianSolver(A, backend).solve(b)
        assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b), backend
        if ref is None:
            ref = x
        # the condition number is ~1e4: one solution to far better than any use of it needs
        assert np.linalg.norm(x - ref) <= 1e-9 * np.linalg.norm(ref), backend


def test_qdldl_is_installed_and_preferred_over_superlu():
    # the default install's fast permissive back end is a required dependency
    assert "qdldl" in available_backends()
    order = list(linsolve.PREFERENCE)
    assert order.index("qdldl") < order.index("superlu")
    if "cholmod" not in available_backends() and "cholespy" not in available_backends():
        assert resolve_backend("auto") == "qdldl"


def test_qdldl_reuses_the_symbolic_factorization_of_one_pattern():
    A = connection_laplacian(400, 5)
    rng = np.random.default_rng(6)
    b = rng.normal(size=A.shape[0]) + 1j * rng.normal(size=A.shape[0])
    first = HermitianSolver(A, "qdldl")
    A2 = (A + sp.diags(rng.random(A.shape[0]))).tocsr()  # same pattern, other values
    second = HermitianSolver(A2, "qdldl", reuse=first)
    fresh = HermitianSolver(A2, "qdldl")
    assert second.reused_symbolic and not fresh.reused_symbolic
    assert np.allclose(second.solve(b), fresh.solve(b), rtol=0, atol=1e-12 * np.abs(fresh.solve(b)).max())
    with pytest.raises(RuntimeError, match="handed over"):
        first.solve(b)
    # another pattern, or a real matrix after a complex one: analysed afresh
    third = HermitianSolver(sp.identity(A.shape[0], format="csr") * 2.0, "qdldl", reuse=second)
    assert not third.reused_symbolic and np.allclose(third.solve(b), b / 2)


def test_the_environment_variable_forces_auto(monkeypatch):
    monkeypatch.setenv("CROSSLIFT_SOLVER", "superlu")
    assert resolve_backend("auto") == "superlu"
    assert HermitianSolver(sp.eye(3)).backend == "superlu"
    assert resolve_backend("qdldl") == "qdldl"  # a named back end is not overridden
    monkeypatch.setenv("CROSSLIFT_SOLVER", "magic")
    with pytest.raises(ValueError, match="CROSSLIFT_SOLVER: unknown solver backend 'magic'"):
        resolve_backend("auto")
    monkeypatch.setenv("CROSSLIFT_SOLVER", "auto")
    assert resolve_backend("auto") == available_backends()[0]
