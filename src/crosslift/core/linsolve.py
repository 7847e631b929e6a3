"""Sparse Hermitian positive-definite solves with a reusable factorization.

The power-field system of CrossLift Sec. 3.4 (``lambda_s L + diag(lambda_c w)``, complex
Hermitian, one unknown per face) and the real seamless-map systems are factored once and solved
for many right-hand sides. Back ends:

* ``"cholmod"``: supernodal CHOLMOD through *cvxopt* (``pip install 'crosslift[fast]'``), the
  fastest (see benchmarks/README.md, Solvers) but GPL-3.0 licensed, so an opt-in extra;
* ``"cholespy"``: CHOLMOD through *cholespy* on the real embedding ``[[Ar, -Ai], [Ai, Ar]]``;
  its wheel compiles CHOLMOD's GPL Supernodal module in, so it is opt-in too;
* ``"qdldl"``: QDLDL (Apache-2.0, a required dependency), a simplicial ``L D L^T`` with the AMD
  ordering, on the real embedding of a complex matrix. The default of the permissive install:
  on a 40k-face run's systems 6 to 60 times faster than SuperLU on the complex power-field
  ones (1 to 11 times on the real ones), 2 to 12 times slower than CHOLMOD
  (benchmarks/solvers.py; benchmarks/README.md, The default install's solver);
* ``"pardiso"``: Intel MKL PARDISO through *pypardiso*, on the real embedding; measured, not
  preferred: no faster than QDLDL on two cores, and MKL (a ~200 MB wheel) is under the Intel
  Simplified Software License, permissive but proprietary;
* ``"superlu"``: scipy's SuperLU (BSD) on the matrix itself, minimum degree on ``A + A^T``,
  symmetric mode without pivoting, so ``U``'s diagonal is ``D`` of ``A = L D L^H`` and tells
  whether ``A`` is positive definite. Always there (scipy), the last fallback; very slow on
  the complex power-field systems (100 s for a 40k-face one, QDLDL 1.5 s);
* ``"superlu-colamd"``: SuperLU with the COLAMD column ordering.

``"auto"`` takes the ``CROSSLIFT_SOLVER`` environment variable's back end where that is set,
else the first installed back end in :data:`PREFERENCE`, fastest first. Every back end refuses
a matrix that is not positive definite (:class:`~crosslift.errors.SolveError`).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from crosslift.errors import SolveError

#: Every back end this module knows.
BACKENDS = ("cholmod", "cholespy", "qdldl", "pardiso", "superlu", "superlu-colamd")


#: Order in which ``"auto"`` tries them (fastest first, by the measurement in the docstring).
PREFERENCE = ("cholmod", "cholespy", "qdldl", "superlu")

#: the package each optional back end needs
_PACKAGE = {"cholmod": "cvxopt", "cholespy": "cholespy", "qdldl": "qdldl", "pardiso": "pypardiso"}


def _installed(backend: str) -> bool:
    try:
        if backend == "cholmod":
            import cvxopt.cholmod  # noqa: F401
        elif backend == "cholespy":
            import cholespy  # noqa: F401
        elif backend == "qdldl":
            import qdldl  # noqa: F401
        elif backend == "pardiso":
            import pypardiso  # noqa: F401
    except ImportError:
        return False
    return backend in BACKENDS


def available_backends() -> list[str]:
    """Installed back ends, in the order ``"auto"`` prefers them."""
    rest = [b for b in BACKENDS if b not in PREFERENCE]
    return [b for b in (*PREFERENCE, *rest) if _installed(b)]


def resolve_backend(backend: str) -> str:
    """Map ``"auto"`` to the preferred installed back end; check a named one is installed.

    ``"auto"`` is the ``CROSSLIFT_SOLVER`` environment variable's back end where that is set (for
    benchmarks and for comparing back ends on one install), else the first installed one of
    :data:`PREFERENCE`.

    Raises
    ------
    ValueError
        Unknown name, or a back end whose package is not installed.
    """
    if backend == "auto":
        forced = os.environ.get("CROSSLIFT_SOLVER", "").strip()
        if forced and forced != "auto":
            try:
                return resolve_backend(forced)
            except ValueError as exc:
                raise ValueError(f"CROSSLIFT_SOLVER: {exc}") from None
        return available_backends()[0]
    if backend not in BACKENDS:
        raise ValueError(f"unknown solver backend '{backend}'; use 'auto' or one of {list(BACKENDS)}")
    if not _installed(backend):
        raise ValueError(
            f"solver backend '{backend}' is not installed (needs "
            f"{_PACKAGE[backend]}); installed: {available_backends()}"
        )
    return backend


class HermitianSolver:
    """Factor a sparse complex Hermitian (or real symmetric) positive-definite matrix once, solve
    many times.

    Parameters
    ----------
    A : (k, k) sparse complex128 or float64
        Hermitian positive-definite matrix (both triangles stored). A real matrix is factored as
        a real one (the seamless-map systems of :mod:`crosslift.quad.seamless`); its solves
        return real arrays for real right-hand sides.
    backend : {"auto", "cholmod", "cholespy", "superlu", "superlu-colamd"}

    Raises
    ------
    SolveError
        The matrix is not positive definite (Cholesky back ends) or singular.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> s = HermitianSolver(sp.csr_matrix([[2, 1j], [-1j, 2]]))
    >>> bool(np.allclose(s.solve(np.array([1, 0])), [2 / 3, 1j / 3]))
    True
    """

    def __init__(self, A: Any, backend: str = "auto", reuse: HermitianSolver | None = None) -> None:
        A = sp.csr_matrix(A)
        # canonical (sorted, no duplicates), so that one pattern always gives the same arrays
        A.sum_duplicates()
        #: the symbolic analysis of ``reuse`` when ``A`` has its sparsity pattern (CHOLMOD): the
        #: ordering and supernodes depend on the pattern only, so the factor is the same as a
        #: fresh one, without the analysis (a third of a factorization's time on the seamless
        #: systems). ``reuse`` hands its factor over and can no longer solve.
        self._reuse = reuse
        #: True for a real symmetric matrix (factored in real arithmetic)
        self.real = not np.iscomplexobj(A.data)
        A = A.astype(np.float64 if self.real else np.complex128)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"matrix must be square, got {A.shape}")
        self.n = A.shape[0]
        self.backend = resolve_backend(backend)
        self.reused_symbolic = False
        t0 = time.perf_counter()
        self.factor_seconds = 0.0
        if self.n == 0:  # nothing to factor (e.g. every unknown is fixed)
            return
        try:
            getattr(self, "_factor_" + self.backend.replace("-", "_"))(A)
        except (ArithmeticError, RuntimeError, ValueError) as exc:  # cholespy: ValueError
            raise SolveError(
                f"the field system could not be factored ({self.backend}: {exc}); the mesh may have "
                "degenerate faces, try re-exporting or remeshing it"
            ) from exc
        #: wall time of the factorization (symbolic and numeric), seconds
        self.factor_seconds = time.perf_counter() - t0

    # ------------------------------------------------------------------------ factorizations

    def _factor_cholmod(self, A):
        import cvxopt
        import cvxopt.cholmod as cholmod

        low = sp.tril(A).tocoo()
        M = cvxopt.spmatrix(
            cvxopt.matrix(low.data), cvxopt.matrix(low.row.astype(np.int64)),
            cvxopt.matrix(low.col.astype(np.int64)), (self.n, self.n), "d" if self.real else "z",
        )
        # cvxopt keeps options in a module-level dict; set what we rely on for every factor.
        cholmod.options["supernodal"] = 2
        cholmod.options["postorder"] = True
        prev = self._same_pattern("_symbolic", (low.shape, low.row.copy(), low.col.copy()))
        if prev is not None:
            self._symbolic, prev._symbolic = prev._symbolic, None  # noqa: SLF001
            self.reused_symbolic = True
        else:
            self._symbolic = cholmod.symbolic(M, uplo="L")
        cholmod.numeric(M, self._symbolic)

    def _factor_cholespy(self, A):
        from cholespy import CholeskySolverD, MatrixType

        R = A.tocoo() if self.real else sp.bmat([[A.real, -A.imag], [A.imag, A.real]], format="coo")
        self._chol = CholeskySolverD(
            R.shape[0], R.row.astype(np.int32), R.col.astype(np.int32),
            R.data.astype(np.float64), MatrixType.COO,
        )

    def _same_pattern(self, factor: str, pattern: tuple):
        """Record ``pattern`` (shape and index arrays of the matrix factored) and return the
        ``reuse`` solver (taken: it is given only once) when it holds ``factor`` of a matrix of
        the same pattern and kind, else None."""
        self._pattern = pattern
        prev, self._reuse = self._reuse, None
        # prev is another HermitianSolver: its private pattern and factors are this class's own
        if prev is None or getattr(prev, factor, None) is None or prev.real != self.real:
            return None
        old = prev._pattern  # noqa: SLF001
        if old[0] != pattern[0] or not all(np.array_equal(a, b) for a, b in zip(old[1:], pattern[1:])):
            return None
        return prev

    def _embed(self, A):
        """``A`` itself when real, else its real embedding ``[[Ar, -Ai], [Ai, Ar]]`` (symmetric,
        positive definite exactly when ``A`` is: ``x^H A x`` is the embedding's form of ``[xr; xi]``)."""
        if self.real:
            return A
        return sp.bmat([[A.real, -A.imag], [A.imag, A.real]], format="csr")

    def _factor_qdldl(self, A):
        import qdldl

        U = sp.triu(self._embed(A), format="csc")
        U.sort_indices()
        # the same pattern: QDLDL's update keeps the AMD ordering and elimination tree (about a
        # third of a factorization) and gives the factor a fresh one would
        prev = self._same_pattern("_ldl", (U.shape, U.indptr.copy(), U.indices.copy()))
        if prev is not None:
            self._ldl, prev._ldl = prev._ldl, None  # noqa: SLF001
            self._ldl.update(U, upper=True)
            self.reused_symbolic = True
        else:
            self._ldl = qdldl.Solver(U, upper=True)
        # L D L^T without pivoting: positive definite exactly when every d > 0 (as for SuperLU below)
        d = self._ldl.factors()[1]
        if not np.all(d > 0):
            raise ArithmeticError(f"the matrix is not positive definite (smallest pivot {d.min():.3g})")

    def _factor_pardiso(self, A):
        import pypardiso

        R = sp.csr_matrix(self._embed(A))
        self._pardiso = pypardiso.PyPardisoSolver(mtype=2)  # real symmetric positive definite
        self._pardiso_A = sp.triu(R, format="csr")
        try:
            self._pardiso.factorize(self._pardiso_A)
        except pypardiso.pardiso_wrapper.PyPardisoError as exc:  # -4: not positive definite
            raise ArithmeticError(str(exc)) from exc

    def _factor_superlu(self, A, spec="MMD_AT_PLUS_A"):
        # No pivoting (threshold 0) and a symmetric permutation: then P A P^T = L U with
        # U = D L^H, and A is positive definite exactly when D > 0. The Cholesky back ends refuse
        # an indefinite matrix by themselves; the smoothest-field iteration relies on that to
        # test its shift, so SuperLU must refuse it too.
        self._lu = spla.splu(sp.csc_matrix(A), permc_spec=spec, diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True))
        d = self._lu.U.diagonal()
        if not np.array_equal(self._lu.perm_r, self._lu.perm_c) or not np.all(d.real > 0):
            raise ArithmeticError(f"the matrix is not positive definite (smallest pivot {d.real.min():.3g})")

    def _factor_superlu_colamd(self, A):
        self._factor_superlu(A, "COLAMD")

    # ------------------------------------------------------------------------ solve

    def inverse_form(self, B: Any) -> np.ndarray:
        """``B' A^-1 B`` for a sparse real ``B`` (k, r), as a dense (r, r) array.

        With CHOLMOD (``A = P' L D L' P``) this is ``Z' D^-1 Z`` with ``Z = L^-1 P B`` from
        sparse triangular solves: a column of ``B`` with a few entries only fills the
        elimination-tree paths above them, so this costs less than ``r`` full solves (the Schur
        complement of the seamless map's integer unknowns, where it and the symbolic reuse make
        the parameterization markedly faster with the same map).
        Other back ends solve with ``B`` densely, 64 columns at a time.
        """
        B = sp.csc_matrix(B)
        r = B.shape[1]
        if self.n == 0 or r == 0:
            return np.zeros((r, r))
        if self.backend == "cholmod" and self.real and not np.iscomplexobj(B.data):
            import cvxopt
            import cvxopt.cholmod as cholmod

            if self._symbolic is None:
                raise RuntimeError("this factorization was handed over to another HermitianSolver (reuse=)")
            c = B.tocoo()
            M = cvxopt.spmatrix(cvxopt.matrix(c.data.astype(np.float64)), cvxopt.matrix(c.row.astype(np.int64)),
                                cvxopt.matrix(c.col.astype(np.int64)), B.shape, "d")
            Z = cholmod.spsolve(self._symbolic, cholmod.spsolve(self._symbolic, M, sys=7), sys=4)
            W = cholmod.spsolve(self._symbolic, Z, sys=6)

            def to_scipy(X):
                return sp.csc_matrix((np.array(X.V).ravel(), (np.array(X.I).ravel(), np.array(X.J).ravel())),
                                     shape=X.size)

            return np.asarray((to_scipy(Z).T @ to_scipy(W)).toarray())
        out = np.zeros((r, r), dtype=np.complex128 if not self.real else np.float64)
        for s0 in range(0, r, 64):
            out[:, s0:s0 + 64] = B.T @ self.solve(B[:, s0:s0 + 64].toarray())
        return out

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``A x = b``.

        Parameters
        ----------
        b : (k,) or (k, r) complex (or real, for a real matrix)

        Returns
        -------
        x : same shape as ``b``; complex128, or float64 for a real matrix and a real ``b``
        """
        if self.real:
            if np.iscomplexobj(b):
                return self.solve(np.real(b)) + 1j * self.solve(np.imag(b))
            b = np.asarray(b, dtype=np.float64)
        else:
            b = np.asarray(b, dtype=np.complex128)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        if self.n == 0:
            return np.zeros_like(b)
        if self.real and self.backend == "cholespy":
            b = np.ascontiguousarray(b)
            x = np.zeros_like(b)
            self._chol.solve(b, x)
            return x
        if self.backend == "cholmod":
            import cvxopt
            import cvxopt.cholmod as cholmod

            if self._symbolic is None:
                raise RuntimeError("this factorization was handed over to another HermitianSolver (reuse=)")
            x = cvxopt.matrix(np.asfortranarray(b.reshape(self.n, -1)))
            cholmod.solve(self._symbolic, x)
            return np.array(x).reshape(b.shape)
        if self.backend in ("qdldl", "pardiso"):
            rb = b if self.real else np.concatenate([b.real, b.imag], axis=0)
            if self.backend == "qdldl":
                if self._ldl is None:
                    raise RuntimeError("this factorization was handed over to another HermitianSolver (reuse=)")
                if rb.ndim == 1:
                    x = self._ldl.solve(rb)
                else:
                    x = np.column_stack([self._ldl.solve(np.ascontiguousarray(c)) for c in rb.T])
            else:
                x = self._pardiso.solve(self._pardiso_A, rb)
            return x if self.real else x[: self.n] + 1j * x[self.n:]
        if self.backend == "cholespy":
            rb = np.ascontiguousarray(np.concatenate([b.real, b.imag], axis=0))
            x = np.zeros_like(rb)
            self._chol.solve(rb, x)
            return x[: self.n] + 1j * x[self.n:]
        return self._lu.solve(b)
