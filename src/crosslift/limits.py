"""The accepted range of every numeric option, and the resource checks made before a stage starts.

:data:`RANGES` is the one table of option ranges: the command line checks flags and config-file
values against it (:mod:`crosslift.cli.options`), and the library checks the same names
(:class:`crosslift.pipeline.FieldOptions`, the quad size), so a value is refused the same way
wherever it comes from, before any stage runs. :func:`require_memory` refuses a render or a solve
whose estimated memory the machine cannot hold, before allocating it.
"""

from __future__ import annotations

import math
import os
import resource
from dataclasses import dataclass

from crosslift.errors import InputError

__all__ = ["Range", "RANGES", "MAX_VIEWS", "MAX_QUADS", "MIN_RESOLUTION", "MAX_RESOLUTION",
           "check_range", "available_memory", "memory_limit_left", "require_memory", "render_bytes", "quad_bytes",
           "solve_bytes", "mesh_file_bytes", "check_quad_count"]

MIN_RESOLUTION = 16  # one rule for render, field and run: below 16 px no structure tensor fits
MAX_RESOLUTION = 8192
# 6 canonical views plus extra views: more views than this add no coverage (the Fibonacci
# sphere at 64 views already samples every direction within 15 degrees) but cost files and memory
MAX_VIEWS = 256
MAX_QUADS = 5_000_000  # about 4 GB for the map and the extraction (quad_bytes)


@dataclass(frozen=True)
class Range:
    """``lo <= value <= hi`` (``<`` where open), finite, an integer when ``integer``."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        return kind + (" " + " and ".join(parts) if parts else "")

    def contains(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not float(value).is_integer():
            return False
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            return False
        return True


RANGES: dict[str, Range] = {
    # views
    "resolution": Range(MIN_RESOLUTION, MAX_RESOLUTION, integer=True),
    "extra_views": Range(0, MAX_VIEWS - 6, integer=True),
    "silhouette_px": Range(0, 1000, integer=True),
    # field
    "lambda_s": Range(0, 1e12, lo_open=True),
    "lambda_c": Range(0, 1e12, lo_open=True),
    "lambda_c_multi": Range(0, 1e12, lo_open=True),
    "sharp_edges": Range(0, 180),
    "rim_transition_angle": Range(0, 45),
    "curvature_smoothing": Range(0, 1e6),
    "curvature_proxy_faces": Range(0, 2**31 - 1, integer=True),
    "region_reference_faces": Range(0, 2**31 - 1, integer=True),
    "field_proxy_faces": Range(0, 2**31 - 1, integer=True),
    "ransac_iterations": Range(1, 100_000, integer=True),
    # geometry prior (its relations, low < high, are checked by FieldOptions.validate)
    "geometry_low": Range(0, 1e6),
    "geometry_high": Range(0, 1e6),
    "geometry_scale": Range(0, 1e6, lo_open=True),
    "geometry_strength": Range(0, 1e6, lo_open=True),
    "geometry_region_cost": Range(0, 1e6),
    "geometry_dipole_radius": Range(0, 1e6),
    "ransac_threshold": Range(0, 90, lo_open=True),
    "seed": Range(0, 2**32 - 1, integer=True),
    # priors
    "samples": Range(1, 64, integer=True),
    "steps": Range(1, 1000, integer=True),
    "dropout": Range(0, 1),
    "jitter": Range(0, 1000),
    "line_width": Range(0, 1000, lo_open=True),
    "contrast": Range(0, 1, lo_open=True),
    "blur": Range(0, 1000),
    "jpeg_quality": Range(1, 100, integer=True),
    # quads
    "scale": Range(0, 1e6, lo_open=True),
    "quads": Range(4, MAX_QUADS, integer=True),
    "time_limit": Range(0, 1e7, lo_open=True),
    "adaptive": Range(0, 1),
    "count_reruns": Range(0, 10, integer=True),
    "symmetry_tolerance": Range(0, 1, lo_open=True),
}


def check_range(name: str, value, label: str | None = None):
    """Raise an :class:`InputError` when ``value`` is outside ``RANGES[name]`` (None passes).

    ``label`` names the option in the message (default ``--name-with-dashes``)."""
    rng = RANGES.get(name)
    if rng is None or value is None:
        return value
    if not rng.contains(value):
        label = label or "--" + name.replace("_", "-")
        raise InputError(f"{label} must be {rng.describe()}, got {value!r}")
    return value


def _status_bytes(field: str) -> int | None:
    """A ``kB`` field of /proc/self/status (``VmSize``) in bytes, or None."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_files() -> tuple[str, str, str, str] | None:
    """(limit file, usage file, stat file, inactive-file key) of this process's memory cgroup
    (v2, else v1), or None."""
    with open("/proc/self/cgroup") as fh:
        lines = [line.strip().split(":", 2) for line in fh if line.count(":") >= 2]
    for _, controllers, rel in lines:
        if controllers == "":
            folder = os.path.join("/sys/fs/cgroup", rel.lstrip("/"))
            if os.path.exists(os.path.join(folder, "memory.max")):
                return (os.path.join(folder, "memory.max"), os.path.join(folder, "memory.current"),
                        os.path.join(folder, "memory.stat"), "inactive_file")
    for _, controllers, rel in lines:
        if "memory" in controllers.split(","):
            folder = os.path.join("/sys/fs/cgroup/memory", rel.lstrip("/"))
            return (os.path.join(folder, "memory.limit_in_bytes"), os.path.join(folder, "memory.usage_in_bytes"),
                    os.path.join(folder, "memory.stat"), "total_inactive_file")
    return None


def _read(path: str) -> str:
    with open(path) as fh:
        return fh.read()


def _cgroup_left() -> int | None:
    """What the memory cgroup of this process may still take: its limit less its usage, of
    which the inactive page cache (reclaimed before the limit bites) is not counted; None
    without a limit."""
    try:
        files = _cgroup_files()
        if files is None:
            return None
        top = _read(files[0]).strip()
        if top == "max" or int(top) >= 1 << 60:
            return None
        used = int(_read(files[1]).strip())
        cache = next((int(v) for k, v in (ln.split() for ln in _read(files[2]).splitlines() if ln.count(" ") == 1)
                      if k == files[3]), 0)
        return max(int(top) - used + cache, 0)
    except (OSError, ValueError, IndexError):
        return None


def memory_limit_left() -> int | None:
    """What the limits on this process still allow, in bytes: its address space
    (``RLIMIT_AS``, ``ulimit -v``) less what it maps, and its cgroup's memory limit; None
    without either. Past them an allocation fails however much the machine has free, and
    OpenBLAS, whose buffers are mapped on demand, then retries for ever."""
    left = []
    try:
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no RLIMIT_AS
        soft = resource.RLIM_INFINITY
    if soft != resource.RLIM_INFINITY:
        left.append(max(soft - (_status_bytes("VmSize") or 0), 0))
    group = _cgroup_left()
    if group is not None:
        left.append(group)
    return min(left) if left else None


def available_memory() -> int:
    """Bytes the machine can still give this process: MemAvailable (else physical memory),
    within :func:`memory_limit_left`."""
    have = _status_meminfo()
    if have is None:
        try:
            have = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
            have = 1 << 62
    limit = memory_limit_left()
    return have if limit is None else min(have, limit)


def _status_meminfo() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def require_memory(nbytes: float, what: str, fix: str) -> None:
    """Refuse (InputError) a step whose estimated memory ``nbytes`` is above what is available."""
    have = available_memory()
    if nbytes > 0.9 * have:
        raise InputError(f"{what} would need about {_gib(nbytes)} of memory but {_gib(have)} is available; {fix}")


# bytes per pixel: the peak of one view's ray cast, and what each finished view keeps (its raster
# and images), measured on icosphere views (benchmarks/README.md, "Constants of the code")
_RENDER_PEAK, _RENDER_KEPT = 280, 110


def render_bytes(n_views: int, resolution: int) -> float:
    """Estimated peak memory of rendering ``n_views`` views of ``resolution``^2 pixels."""
    px = float(resolution) ** 2
    return px * (_RENDER_PEAK + _RENDER_KEPT * max(int(n_views) - 1, 0))


# the power-field solver (operator, factorization, solve) with the curvature fit and its
# constraints, per face over the loaded mesh, with room above the peak measured on subdivided
# scans (benchmarks/scale.py --field-memory; fill-in grows slowly). Estimates from small spheres,
# where the fixed cost weighs, refused large scans that fit (benchmarks/README.md, "Memory of the
# field solve")
_SOLVE_PER_FACE = 3000


def solve_bytes(n_faces: int) -> float:
    """Estimated peak memory of the field solve on ``n_faces`` faces."""
    return float(_SOLVE_PER_FACE) * int(n_faces)


# reading a mesh file (OBJ, OFF, PLY): per byte of the file (its bytes, the tokenizer's masks,
# the records joined and parsed, the triangles fanned) and per line of a text file (line starts
# and ends, the tag masks), with room above the peaks of the vectorized OBJ reader (10 per byte),
# the line-by-line one (14 per byte, 480 per line) and the PLY reader (ASCII 11, binary 9 per
# byte) on a sphere of 330k faces
_TEXT_PER_BYTE, _TEXT_PER_LINE = 12, 64


def mesh_file_bytes(n_bytes: int, n_lines: int = 0) -> float:
    """Estimated peak memory of parsing a mesh file of ``n_bytes`` bytes and (text) ``n_lines`` lines."""
    return float(_TEXT_PER_BYTE) * n_bytes + float(_TEXT_PER_LINE) * n_lines


def quad_bytes(n_quads: float) -> float:
    """Estimated memory of parameterizing and extracting about ``n_quads`` quads (the map is
    refined to the quads; about 800 bytes per quad across the walks and the repair)."""
    return 800.0 * float(n_quads)


def check_quad_count(n_quads: float, how: str) -> None:
    """Refuse a quad size that gives fewer than 1 or more than :data:`MAX_QUADS` quads, or more
    than the memory holds; ``how`` says which option chose it."""
    if not math.isfinite(n_quads) or n_quads > MAX_QUADS:
        raise InputError(f"{how} asks for about {n_quads:.3g} quads, more than the {MAX_QUADS:,} allowed; "
                         "use a smaller --scale or --quads")
    if n_quads < 1:
        raise InputError(f"{how} gives fewer than one quad (about {n_quads:.3g}) on this mesh; "
                         "use a larger --scale or --quads")
    require_memory(quad_bytes(n_quads), f"{how} (about {n_quads:,.0f} quads)", "use a smaller --scale or --quads")
