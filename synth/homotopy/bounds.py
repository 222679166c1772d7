"""Limits of a homotopy run, checked before any path is tracked.

An ab-initio start system has as many paths as its root count, and Bertini keeps every path's
start point, endpoint and metadata for the whole solve: Example 1's total degree (2²⁶ ≈ 6.7e7
paths) asked for ~18 GB within 40 s before this check existed. So the root count and the memory
it needs are known before the solve starts, and a run above the limits is refused in one line
with the numbers. Threads are capped too: Bertini given 10⁶ threads segfaults.
"""

from __future__ import annotations

import os

from ..core.errors import SpecError

#: largest ``max_paths`` accepted: 10⁸ paths need ≥ 200 GB of path state (see PATH_BYTES_*)
MAX_PATHS_CAP = 100_000_000

#: bytes of path state per path: measured peak RSS growth of a Bertini 2 total-degree solve
#: (double precision, one thread) was 2.1 kB/path at 10 unknowns and 2.7 kB/path at 11; the
#: model below (1 kB + 160 B per unknown) is at or above both, so the estimate errs high
PATH_BYTES_BASE = 1024
PATH_BYTES_PER_UNKNOWN = 160

#: share of the memory available when the run starts that path state may take by default
MEMORY_SHARE = 0.5

#: tracking threads per core accepted (more only oversubscribes the cores)
THREADS_PER_CORE = 4
MAX_THREADS = 256


class HomotopyLimit(SpecError):
    """A run that would exceed a limit (paths, memory, threads), or a limit that is not a whole
    number: the field (``max_paths``, ``workers``) and the numbers, one line."""


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def max_threads() -> int:
    """Most tracking threads (or local worker processes) a run may ask for on this machine."""
    return max(1, min(MAX_THREADS, THREADS_PER_CORE * cores()))


def available_memory() -> int:
    """Bytes the kernel says can be allocated now without swapping (``MemAvailable``), else the
    physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8 * 1024**3


def path_bytes(nx: int) -> int:
    """Estimated path state of one path of a system in ``nx`` unknowns."""
    return PATH_BYTES_BASE + PATH_BYTES_PER_UNKNOWN * int(nx)


def memory_needed(n_paths: int, nx: int) -> int:
    """Estimated bytes of path state for ``n_paths`` paths in ``nx`` unknowns."""
    return int(n_paths) * path_bytes(nx)


def default_memory_limit() -> int:
    return int(MEMORY_SHARE * available_memory())


def gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e8 else f"{n / 1e6:.3g} MB"


def check_whole(value: object, name: str, lo: int, hi: int) -> int:
    """``value`` as an int in ``lo..hi`` (a bool, a float or a string is refused, not truncated)."""
    import numbers

    expected = f"expected a whole number from {lo:,} to {hi:,}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise HomotopyLimit(name, f"{expected}, got {type(value).__name__} {value!r}"[:300])
    v = int(value)
    if not lo <= v <= hi:
        raise HomotopyLimit(name, f"{expected}, got {v:,}")
    return v


def check_max_paths(value: object) -> int:
    """A whole number of at least 1; above :data:`MAX_PATHS_CAP` it is returned as it is, for the
    caller to refuse once the root counts are known (the line then names them)."""
    big = isinstance(value, int) and not isinstance(value, bool) and value > MAX_PATHS_CAP
    return int(value) if big else check_whole(value, "max_paths", 1, MAX_PATHS_CAP)


def check_workers(workers: object) -> int | None:
    """``None`` (all cores) or a thread count this machine can start."""
    if workers is None:
        return None
    return check_whole(workers, "workers", 1, max_threads())


def check_memory(method: str, n_paths: int, nx: int, limit: int | None = None) -> int:
    """Refuse ``n_paths`` paths whose estimated state exceeds ``limit`` bytes (default: half of the
    memory available now); returns the estimate."""
    need = memory_needed(n_paths, nx)
    lim = default_memory_limit() if limit is None else int(limit)
    if need > lim:
        how = "the limit given" if limit is not None else \
            f"{MEMORY_SHARE:.0%} of the {gb(available_memory())} available"
        raise HomotopyLimit("max_memory", f"{method}: {n_paths:,} paths × {path_bytes(nx):,} B of "
                            f"path state ({nx} unknowns) ≈ {gb(need)}, more than {gb(lim)} ({how}); "
                            f"lower max_paths for monodromy, or raise the memory limit")
    return need
