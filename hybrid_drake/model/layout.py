"""Indices of a named port layout, for kernels.

A kernel cannot take a `namedview`, but numba reads an `IntEnum`'s members as compile-time
constants: `E = field_indices(EstimatedState)` lets a kernel write `est[E.vx]` where it would
have written `est[3]`, and a layout that changes order changes the kernel with it (the kernel
cache is keyed on the contracts too: `model/jit.py`). A run of fields (`cp_FR_x` .. `cp_HL_z`)
is indexed from its first member: `est[E.cp_FR_x + 3 * leg + axis]`.
"""

from __future__ import annotations

from enum import IntEnum


def field_indices(view: type, name: str | None = None) -> type[IntEnum]:
    """An IntEnum whose members are `view`'s fields (a namedview class) at their indices."""
    fields = view.get_fields()
    return IntEnum(name or f"{view.__name__}Index", {f: i for i, f in enumerate(fields)})
