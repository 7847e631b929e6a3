"""Sparse Hermitian positive-definite solves with a reusable factorization.

Two back ends, chosen by measurement (``benchmarks/field_solve.py``):

* ``"cholmod"``-style Cholesky through *cholespy* (real, so a complex Hermitian system
  ``A = Ar + i Ai`` is solved through its real embedding ``[[Ar, -Ai], [Ai, Ar]]``);
* scipy's SuperLU on the complex matrix (always available).

``"auto"`` takes cholespy when it imports, because it was faster on the real system (see the
benchmark table in the README); SuperLU is the fallback.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["HermitianSolver", "available_backends"]


def available_backends() -> list[str]:
    out = []
    try:
        import cholespy  # noqa: F401

        out.append("cholespy")
    except ImportError:
        pass
    out.append("superlu")
    return out


class HermitianSolver:
    """Factor a sparse complex Hermitian positive-definite matrix once, solve many times.

    Parameters
    ----------
    A : (k, k) sparse complex128
        Hermitian positive-definite matrix.
    backend : {"auto", "cholespy", "superlu"}
    """

    def __init__(self, A, backend: str = "auto"):
        A = sp.csr_matrix(A)
        self.n = A.shape[0]
        if backend == "auto":
            backend = available_backends()[0]
        self.backend = backend
        if backend == "cholespy":
            from cholespy import CholeskySolverD, MatrixType

            Ar = A.real
            Ai = A.imag
            R = sp.bmat([[Ar, -Ai], [Ai, Ar]], format="coo")
            self._chol = CholeskySolverD(
                2 * self.n, R.row.astype(np.int32), R.col.astype(np.int32),
                R.data.astype(np.float64), MatrixType.COO,
            )
        elif backend == "superlu":
            self._lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")
        else:
            raise ValueError(f"unknown solver backend '{backend}'; use one of {available_backends()}")

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``A x = b`` for ``b`` of shape (k,) or (k, r), complex."""
        b = np.asarray(b, dtype=np.complex128)
        if self.backend == "cholespy":
            rb = np.ascontiguousarray(np.concatenate([b.real, b.imag], axis=0))
            x = np.zeros_like(rb)
            self._chol.solve(rb, x)
            return x[: self.n] + 1j * x[self.n:]
        return self._lu.solve(b)
