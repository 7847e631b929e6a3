"""Sparse Hermitian positive-definite solves with a reusable factorization.

The power-field system of CrossLift Sec. 3.4 (``lambda_s L + diag(lambda_c w)``, complex
Hermitian, one unknown per face) is factored once and solved for many right-hand sides.
Back ends:

* ``"cholmod"``: supernodal CHOLMOD through *cvxopt* on the complex matrix itself (LL^H);
* ``"cholespy"``: CHOLMOD through *cholespy*, which takes real matrices only, so a complex
  system ``A = Ar + i Ai`` is solved through its real embedding ``[[Ar, -Ai], [Ai, Ar]]``
  (twice the size);
* ``"superlu"``: scipy's SuperLU on the complex matrix (minimum degree on ``A + A^T``), always
  available; ``"superlu-colamd"`` is the same with the COLAMD column ordering.

``"auto"`` takes the first installed back end in :data:`PREFERENCE`, which is ordered by the
measurement below.

Measurement (``python benchmarks/field_solve.py``, 2026-12-14, this project's 2-core x86 machine
shared with other jobs, load average about 3; best of 3 runs). The real system: a
curvature-constrained 4-RoSy solve on shared meshes refined by Loop subdivision (spot_remeshed;
homer x4; bunny x16; homer x16). "factor" is the symbolic + numeric factorization, "solve" a
further solve with new targets reusing matrix and factor, "first" the whole first
``PowerFieldSolver.solve`` (assembly, factor, solve, normalisation), "peak MB" the extra peak
resident memory of the process during the two solves (``VmHWM`` after a reset minus ``VmRSS``
before):

======== ================ ======== ======== ======== ========
faces    backend          factor s solve s  first s  peak MB
======== ================ ======== ======== ======== ========
10530    cholmod          0.017    0.004    0.025    12
10530    cholespy         0.074    0.005    0.082    21
10530    superlu          0.031    0.004    0.040    15
10530    superlu-colamd   0.047    0.005    0.055    20
48000    cholmod          0.076    0.018    0.107    55
48000    cholespy         0.408    0.018    0.438    95
48000    superlu          0.168    0.016    0.197    69
48000    superlu-colamd   0.293    0.024    0.328    100
111456   cholmod          0.227    0.045    0.304    138
111456   cholespy         1.426    0.047    1.501    255
111456   superlu          2.029    0.052    2.140    181
111456   superlu-colamd   13.638   0.067    13.848   279
192000   cholmod          0.406    0.082    0.555    234
192000   cholespy         2.678    0.081    2.826    408
192000   superlu          1.186    0.078    1.328    307
192000   superlu-colamd   2.187    0.116    2.372    480
======== ================ ======== ======== ======== ========

CHOLMOD through cvxopt is the fastest at every size (3 to 9 times cholespy, which factors the
real embedding of twice the size; 2 to 9 times SuperLU, whose LU ignores the symmetry and whose
time depends strongly on the ordering) and needs the least memory, so ``"auto"`` takes it; a
100k-face first solve takes about 0.3 s. On a heavily loaded machine (load average 6 on 2
cores) every back end was 2 to 50 times slower, SuperLU most (up to 10 s at 48k faces).
With the machine quiet (load average 0.7) the cholmod rows were the same within 2 %, and the
smoothest field (``--smooth``: no constraints, inverse subspace iteration, two factorizations)
took 0.12 s, 2.3 s and 3.6 s at 10k, 111k and 192k faces.
Without cvxopt, cholespy comes next although SuperLU beat it at three of the four sizes:
its time is predictable (SuperLU's varies sevenfold with the ordering and mesh, and under load
it was the slowest by far), and as a Cholesky it refuses an indefinite matrix, which the
smoothest-field iteration relies on to test its shift.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from crosslift.errors import SolveError

#: Every back end this module knows.
BACKENDS = ("cholmod", "cholespy", "superlu", "superlu-colamd")


#: Order in which ``"auto"`` tries them (fastest first, by the measurement in the docstring).
PREFERENCE = ("cholmod", "cholespy", "superlu")


def _installed(backend: str) -> bool:
    try:
        if backend == "cholmod":
            import cvxopt.cholmod  # noqa: F401
        elif backend == "cholespy":
            import cholespy  # noqa: F401
    except ImportError:
        return False
    return backend in BACKENDS


def available_backends() -> list[str]:
    """Installed back ends, in the order ``"auto"`` prefers them."""
    rest = [b for b in BACKENDS if b not in PREFERENCE]
    return [b for b in (*PREFERENCE, *rest) if _installed(b)]


def resolve_backend(backend: str) -> str:
    """Map ``"auto"`` to the preferred installed back end; check a named one is installed.

    Raises
    ------
    ValueError
        Unknown name, or a back end whose package is not installed.
    """
    if backend == "auto":
        return available_backends()[0]
    if backend not in BACKENDS:
        raise ValueError(f"unknown solver backend '{backend}'; use 'auto' or one of {list(BACKENDS)}")
    if not _installed(backend):
        raise ValueError(
            f"solver backend '{backend}' is not installed (needs "
            f"{'cvxopt' if backend == 'cholmod' else 'cholespy'}); installed: {available_backends()}"
        )
    return backend


class HermitianSolver:
    """Factor a sparse complex Hermitian (or real symmetric) positive-definite matrix once, solve
    many times.

    Parameters
    ----------
    A : (k, k) sparse complex128 or float64
        Hermitian positive-definite matrix (both triangles stored). A real matrix is factored as
        a real one (the seamless-map systems of :mod:`crosslift.parameterization`); its solves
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

    def __init__(self, A, backend: str = "auto"):
        A = sp.csr_matrix(A)
        #: True for a real symmetric matrix (factored in real arithmetic)
        self.real = not np.iscomplexobj(A.data)
        A = A.astype(np.float64 if self.real else np.complex128)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"matrix must be square, got {A.shape}")
        self.n = A.shape[0]
        self.backend = resolve_backend(backend)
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
        self._symbolic = cholmod.symbolic(M, uplo="L")
        cholmod.numeric(M, self._symbolic)

    def _factor_cholespy(self, A):
        from cholespy import CholeskySolverD, MatrixType

        R = A.tocoo() if self.real else sp.bmat([[A.real, -A.imag], [A.imag, A.real]], format="coo")
        self._chol = CholeskySolverD(
            R.shape[0], R.row.astype(np.int32), R.col.astype(np.int32),
            R.data.astype(np.float64), MatrixType.COO,
        )

    def _factor_superlu(self, A, spec="MMD_AT_PLUS_A"):
        self._lu = spla.splu(sp.csc_matrix(A), permc_spec=spec, options=dict(SymmetricMode=True))

    def _factor_superlu_colamd(self, A):
        self._factor_superlu(A, "COLAMD")

    # ------------------------------------------------------------------------ solve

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

            x = cvxopt.matrix(np.asfortranarray(b.reshape(self.n, -1)))
            cholmod.solve(self._symbolic, x)
            return np.array(x).reshape(b.shape)
        if self.backend == "cholespy":
            rb = np.ascontiguousarray(np.concatenate([b.real, b.imag], axis=0))
            x = np.zeros_like(rb)
            self._chol.solve(rb, x)
            return x[: self.n] + 1j * x[self.n:]
        return self._lu.solve(b)
