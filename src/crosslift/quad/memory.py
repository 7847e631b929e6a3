"""Memory guard of the seamless solve: estimate its peak before it starts.

The peak of :func:`crosslift.quad.seamless.parameterize` grows linearly with the triangles
(the sparse factorization of about one unknown per vertex copy, its fill, the sparse energy
matrices and the per-face arrays; the dense Schur complement over the integer unknowns is a few
hundred squared). The estimate per face lies above the peak RSS measured over the call
(``benchmarks/scale.py --memory`` on Loop-subdivided shared meshes; benchmarks/README.md, "Memory
of the seamless solve"), so that it errs on the side of refusing early over being killed by the
kernel.
"""

from __future__ import annotations

from crosslift.limits import memory_limit_left

__all__ = ["BYTES_PER_FACE", "solve_memory", "available_memory", "check_memory", "refuse_line"]

BYTES_PER_FACE = 8192
# what the process keeps besides the solve (input mesh, field, extraction to come)
HEADROOM = 0.8


def solve_memory(n_faces: int) -> int:
    """Estimated peak bytes of the seamless solve of ``n_faces`` triangles."""
    return int(BYTES_PER_FACE * n_faces)


def available_memory() -> int | None:
    """``MemAvailable`` of /proc/meminfo in bytes, within what the process's limits still allow
    (:func:`crosslift.limits.memory_limit_left`: ``ulimit -v``, a cgroup); None where neither
    is known."""
    have = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    have = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        have = None
    limit = memory_limit_left()
    if limit is None:
        return have
    return limit if have is None else min(have, limit)


def check_memory(n_faces: int, available: int | None = None) -> tuple[bool, int, int]:
    """(fits, needed bytes, available bytes) for a solve of ``n_faces`` triangles; fits is
    True when the available memory is unknown."""
    need = solve_memory(n_faces)
    have = available_memory() if available is None else available
    if have is None:
        return True, need, 0
    return need <= HEADROOM * have, need, have


def refuse_line(n_faces: int, need: int, have: int, working_mesh: str) -> str:
    """One line: how much the solve needs, what is available, the size that fits."""
    fit = int(HEADROOM * have / BYTES_PER_FACE)
    fix = (f"decimate the mesh to about {fit} triangles or use --working-mesh auto"
           if working_mesh == "off" else
           f"ask for fewer quads (--quads or a smaller --scale) so that the working mesh has at most {fit} triangles")
    return (f"the seamless solve of {n_faces} triangles needs about {need / 2**30:.1f} GB but only "
            f"{have / 2**30:.1f} GB of memory are available; {fix}")
