"""The one way this project compiles numeric kernels: numba's nopython JIT, cached on disk.

Why (issue 10): the 500 Hz blocks' math is hundreds of small numpy operations a tick, each 1-5 us
of interpreter and dispatch on 3x3-to-22x22 arrays; Drake's dispatch of a Python block costs only
about 3.5 us an event (12 trivial LeafSystems at 500 Hz: 21 ms of CPU per simulated s), so the
cost is the Python inside the blocks. A kernel compiled here runs the same arithmetic in one call.

Rules for a kernel (`@kernel`):
- numpy arrays and floats in, arrays and floats out: it stays a plain function of the block's math,
  testable without a Context (`fn.py_func` is the interpreted original).
- float64 arrays, C-contiguous, of one dtype per argument, so that one compiled signature serves
  every call: a new signature in the 500 Hz loop would compile there. Blocks call their kernels
  once when built (`warm_up`) so that compiling, or loading from the cache, never lands in a tick.
  A read-only array is a signature of its own: Drake's `get_value()` of a Context's state hands
  numpy a read-only view, so warm up with the arrays the tick really passes (`read_only` below).
- IEEE arithmetic (no fastmath): NaN checks inside kernels keep their meaning. error_model
  "numpy": a division by zero gives inf/nan, as numpy does, never an exception in a tick.
- nogil: a kernel releases the GIL (the MPC's thread mode, the hardware's threads).

`NUMBA_DISABLE_JIT=1` in the environment runs every kernel as plain Python (for debugging).

The cache: numba keys a cached kernel on its own source file only, and freezes into it the globals
it read (the layouts' indices of `model/layout.py`, say) and the kernels of other files it calls; a
contract or a called kernel changed elsewhere would leave it compiled against the old one. So the
cache lives under the user's cache folder in a directory named by a hash of every source file of
the package (the hardware one too): any change starts a fresh cache (and the oldest are removed,
the newest few kept). `NUMBA_CACHE_DIR` set in the environment is used as it is.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numba
import numpy as np

F = TypeVar("F", bound=Callable)


def _sources_hash() -> str:
    """A short hash of the package's source files (kernels, and the contracts they read as constants)."""
    roots = {Path(__file__).parents[1]}  # hybrid_drake/; installed, hardware/ lies inside it
    spec = importlib.util.find_spec("hybrid_drake.hardware")  # a checkout maps it to its own folder
    roots |= {Path(p) for p in (spec.submodule_search_locations or [])} if spec else set()
    h = hashlib.sha256()
    for f in sorted({f for root in roots for f in root.rglob("*.py")}):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


CACHES_KEPT = 4  # cache directories of earlier sources kept beside the current one


def _use_cache_dir() -> None:
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hybrid-drake"
    here = root / f"numba-{_sources_hash()}"
    if not here.is_dir():
        older = sorted(root.glob("numba-*"), key=lambda d: d.stat().st_mtime, reverse=True)
        for d in older[CACHES_KEPT:]:
            shutil.rmtree(d, ignore_errors=True)
        here.mkdir(parents=True, exist_ok=True)
    # In the environment too: numba re-reads its config from it, and child processes (the virtual
    # robot, sweep workers) share the cache.
    os.environ["NUMBA_CACHE_DIR"] = str(here)
    numba.config.reload_config()


if "NUMBA_CACHE_DIR" not in os.environ:  # before any kernel is decorated: the locator reads it then
    _use_cache_dir()


def kernel(fn: F) -> F:
    """`fn` compiled by numba in nopython mode, cached on disk, IEEE arithmetic, GIL released."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only float64 copy of `a`, as a Context's state reaches a kernel (for `warm_up`)."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def warm_up(*calls: tuple[Callable, tuple]) -> None:
    """Call each (kernel, args) once: compile, or load from the cache, outside the loop."""
    for fn, args in calls:
        fn(*args)
