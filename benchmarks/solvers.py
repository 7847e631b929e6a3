"""Every sparse back end on the systems a ``crosslift run`` actually factors.

Step 1 (``--capture``) runs ``crosslift.run`` on shared meshes with
:class:`crosslift.core.linsolve.HermitianSolver` instrumented: every matrix it is asked to factor
is kept (with the module that asked, the kind -- complex Hermitian power-field systems, real
seamless-map / Poisson / density systems -- and how many right-hand sides it was solved for),
together with the run's total time in factorizations and solves. Step 2 factors each kept system
with every installed back end and prints one table: system, size, nonzeros, each back end's
factor + solve time, and the relative residual ``|A x - b| / |b|`` and the difference to the
first back end's solution.

Usage::

    python benchmarks/solvers.py [--meshes spot/spot_remeshed.obj bumpy-cube.obj] [--quads 2000]
                                 [--backends all] [--largest 4]

``--run-backend`` is the back end of the captured run itself (default ``"auto"``); SuperLU
takes about 100 s per complex factorization of bumpy-cube, so leave it out there
(``--backends cholmod qdldl``) unless that is the point. Measured tables: benchmarks/README.md,
"The default install's solver".

The systems are the distinct ones of the run (a system factored twice with the same pattern and
values appears once); ``--largest`` keeps the largest few of each kind, so the table stays short.
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
import time

import numpy as np
import scipy.sparse as sp

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "meshes")


def capture(mesh: str, quads: int | None) -> tuple[list[dict], dict]:
    """Run the pipeline on ``mesh`` and keep every matrix HermitianSolver factors."""
    import crosslift
    from crosslift.core import linsolve

    systems: list[dict] = []
    totals = {"factor": 0.0, "solve": 0.0, "inverse_form": 0.0, "factors": 0, "solves": 0}
    orig_init = linsolve.HermitianSolver.__init__
    orig_solve = linsolve.HermitianSolver.solve
    orig_inv = linsolve.HermitianSolver.inverse_form
    depth = {"n": 0}

    def init(self, A, backend="auto", reuse=None):
        caller = inspect.stack()[1]
        where = f"{os.path.basename(caller.filename)[:-3]}.{caller.function}"
        orig_init(self, A, backend, reuse)
        totals["factor"] += self.factor_seconds
        totals["factors"] += 1
        self._bench = {"where": where, "A": sp.csr_matrix(A), "rhs": 0}
        systems.append(self._bench)

    def solve(self, b):
        top = depth["n"] == 0
        depth["n"] += 1
        t0 = time.perf_counter()
        try:
            return orig_solve(self, b)
        finally:
            depth["n"] -= 1
            if top:
                totals["solve"] += time.perf_counter() - t0
                totals["solves"] += 1
                if hasattr(self, "_bench"):
                    self._bench["rhs"] += 1 if np.ndim(b) == 1 else np.shape(b)[1]

    def inverse_form(self, B):
        t0 = time.perf_counter()
        depth["n"] += 1
        try:
            return orig_inv(self, B)
        finally:
            depth["n"] -= 1
            totals["inverse_form"] += time.perf_counter() - t0
            if hasattr(self, "_bench"):
                self._bench["rhs"] += sp.csc_matrix(B).shape[1]

    linsolve.HermitianSolver.__init__ = init  # type: ignore[method-assign]
    linsolve.HermitianSolver.solve = solve  # type: ignore[method-assign]
    linsolve.HermitianSolver.inverse_form = inverse_form  # type: ignore[method-assign]
    try:
        t0 = time.perf_counter()
        kw = {"quad_options": {"quads": quads}} if quads else {}
        crosslift.run(os.path.join(SHARED, mesh), **kw)
        totals["run"] = time.perf_counter() - t0
    finally:
        linsolve.HermitianSolver.__init__ = orig_init  # type: ignore[method-assign]
        linsolve.HermitianSolver.solve = orig_solve  # type: ignore[method-assign]
        linsolve.HermitianSolver.inverse_form = orig_inv  # type: ignore[method-assign]
    return systems, totals


def distinct(systems: list[dict], largest: int) -> list[dict]:
    seen, out = set(), []
    for s in systems:
        A = s["A"]
        key = (A.shape, A.nnz, A.data[: 64].tobytes(), s["where"])
        if A.shape[0] == 0 or key in seen:
            continue
        seen.add(key)
        out.append(s)
    kept = []
    for where in dict.fromkeys(s["where"] for s in out):
        group = sorted((s for s in out if s["where"] == where), key=lambda s: -s["A"].shape[0])
        kept += group[:largest]
    return kept


def bench(A, backend: str, rhs: int, repeat: int) -> tuple[float, float, np.ndarray | None, float, str]:
    """(factor s, solve s for ``rhs`` right-hand sides, x of the first, residual, error)."""
    from crosslift.core.linsolve import HermitianSolver

    rng = np.random.default_rng(0)
    n = A.shape[0]
    real = not np.iscomplexobj(A.data)
    b = rng.standard_normal((n, max(rhs, 1)))
    if not real:
        b = b + 1j * rng.standard_normal((n, max(rhs, 1)))
    best_f = best_s = np.inf
    x = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            s = HermitianSolver(A, backend)
        except Exception as exc:  # noqa: BLE001 -- a back end refusing a system is a result
            return np.nan, np.nan, None, np.nan, str(exc).split(";")[0][:60]
        t1 = time.perf_counter()
        X = s.solve(b)
        t2 = time.perf_counter()
        best_f, best_s = min(best_f, t1 - t0), min(best_s, t2 - t1)
        x = X[:, 0]
    assert x is not None
    res = float(np.linalg.norm(A @ x - b[:, 0]) / np.linalg.norm(b[:, 0]))
    return best_f, best_s, x, res, ""


def main(argv=None) -> int:
    from crosslift.core import linsolve

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="+", default=["spot/spot_remeshed.obj", "bumpy-cube.obj"])
    ap.add_argument("--quads", type=int, default=None, help="target quad count (default: the run's)")
    ap.add_argument("--backends", nargs="+", default=["all"])
    ap.add_argument("--largest", type=int, default=2, help="systems kept per calling function")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--run-backend", default=None, help="the back end of the captured run (default auto)")
    ap.add_argument("--max-rhs", type=int, default=64, help="right-hand sides timed per system at most")
    args = ap.parse_args(argv)
    if args.run_backend:
        linsolve.PREFERENCE = (args.run_backend,)
    backends = linsolve.available_backends() if args.backends == ["all"] else args.backends
    print(f"# back ends: {backends}; auto = {linsolve.resolve_backend('auto')}; load {os.getloadavg()[0]:.2f}")
    for mesh in args.meshes:
        systems, totals = capture(mesh, args.quads)
        print(f"\n## {mesh}: run {totals['run']:.1f} s on {linsolve.resolve_backend('auto')}: "
              f"{totals['factors']} factorizations {totals['factor']:.2f} s, {totals['solves']} solves "
              f"{totals['solve']:.2f} s, inverse forms {totals['inverse_form']:.2f} s")
        head = f"{'system':34s} {'kind':7s} {'n':>7s} {'nnz':>8s} {'rhs':>5s}"
        print(head + "".join(f" | {b:>22s}" for b in backends))
        print(" " * len(head) + "".join(f" | {'factor  solve  resid':>22s}" for _ in backends))
        for s in distinct(systems, args.largest):
            A = s["A"]
            kind = "real" if not np.iscomplexobj(A.data) else "complex"
            rhs = min(max(s["rhs"], 1), args.max_rhs)
            row = f"{s['where'][:34]:34s} {kind:7s} {A.shape[0]:7d} {A.nnz:8d} {s['rhs']:5d}"
            ref = None
            for b in backends:
                f, t, x, res, err = bench(A, b, rhs, args.repeat)
                if err:
                    row += f" | {'refused: ' + err[:13]:>22s}"
                    continue
                if ref is None:
                    ref = x
                dev = float(np.linalg.norm(x - ref) / max(np.linalg.norm(ref), 1e-300))
                row += f" | {f:6.3f} {t:6.3f} {res:7.1e}"
                if dev > 1e-6:
                    row += f" dx{dev:.0e}"
            print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
