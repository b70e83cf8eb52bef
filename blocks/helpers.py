"""Helpers shared by the block modules: parameter checks and expansions on the Python side,
the packing of the linear blocks' coefficients, and the kernels several block types share.

Nothing here is a block; the engine never imports this module. Kernels given here follow the
contract of :mod:`blocksim.block` and are assigned to a block class as
``output = staticmethod(copy_input)``.
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import Block, ParamError, WidthError


def per_element(name: str, values, width: int, port: str = "u") -> np.ndarray:
    """A scalar or one value per element, expanded to ``width`` elements (a new array)."""
    v = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    if v.size == 1:
        return np.full(width, float(v[0]))
    if v.size != width:
        raise WidthError(port, f"parameter '{name}' has {v.size} elements but input '{port}' has width {width}")
    return v.copy()


def check_len(name: str, values, width: int | None, port: str = "u") -> None:
    """Raise WidthError unless parameter ``name`` has one element or ``width`` (when known)."""
    n = np.atleast_1d(np.asarray(values)).size
    if width is not None and n not in (1, width):
        raise WidthError(port, f"parameter '{name}' has {n} elements but input '{port}' has width {width}")


def vector_width(values) -> int | None:
    """The width a vector parameter implies (None for a scalar, which fits any width)."""
    n = np.atleast_1d(np.asarray(values)).size
    return n if n > 1 else None


def input_width(name: str, values, width: int | None, port: str = "u") -> int | None:
    """The width of input ``port`` of a block whose parameter ``name`` is a scalar or one value
    per element: ``width`` when known (checked against the parameter), else the parameter's."""
    check_len(name, values, width, port)
    return width if width is not None else vector_width(values)


def limits(values: dict) -> tuple[float, float]:
    """``(lower, upper)`` of a block with those two parameters; raises ParamError if lower > upper."""
    lo, hi = float(values["lower"]), float(values["upper"])
    if lo > hi:
        raise ParamError(f"parameter 'lower' = {lo:g} must not exceed 'upper' = {hi:g}")
    return lo, hi


def sample_period(block: Block) -> float:
    """The block's resolved sample period in s; raises ParamError when it is not discrete."""
    ts = float(block.period_s)
    if not (ts > 0.0 and math.isfinite(ts)):
        raise ParamError(f"block type '{block.type_name}' needs a discrete sample period, got {ts:g} s "
                         "(set 'sample_time' or drive it from a discrete block)")
    return ts


def tf_coefficients(num, den, variable: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """Check a proper transfer function given in descending powers of ``variable`` and return
    ``(b, a, feedthrough)``: ``b`` the numerator padded to ``len(den)`` and both divided by
    ``den[0]``, ``a`` the normalised denominator (``a[0] == 1``), ``feedthrough`` whether
    ``b[0] != 0`` (numerator of the same degree as the denominator)."""
    num = np.atleast_1d(np.asarray(num, dtype=float)).ravel()
    den = np.atleast_1d(np.asarray(den, dtype=float)).ravel()
    if den.size == 0:
        raise ParamError("parameter 'den' must have at least one coefficient")
    if num.size == 0:
        raise ParamError("parameter 'num' must have at least one coefficient")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ParamError("parameters 'num' and 'den' must be finite numbers")
    if den[0] == 0.0:
        raise ParamError(f"parameter 'den': the leading coefficient (highest power of {variable}) must be nonzero")
    if num.size > den.size:
        raise ParamError(f"parameters 'num'/'den': the transfer function must be proper "
                         f"(len(num) = {num.size} > len(den) = {den.size})")
    b = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    a = den / den[0]
    return b, a, bool(b[0] != 0.0)


def ss_matrices(values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check the A, B, C, D parameters of a state-space block; returns float copies.
    A scalar ``D = 0`` stands for a zero matrix of the right size."""
    A, B, C, D = (np.asarray(values[k], dtype=float) for k in ("A", "B", "C", "D"))
    n = A.shape[0]
    if A.shape != (n, n) or n == 0:
        raise ParamError(f"parameter 'A' must be a square matrix, got shape {A.shape[0]}x{A.shape[1]}")
    if B.shape[0] != n:
        raise ParamError(f"parameter 'B' must have {n} rows (one per state), got {B.shape[0]}")
    if C.shape[1] != n:
        raise ParamError(f"parameter 'C' must have {n} columns (one per state), got {C.shape[1]}")
    m, q = B.shape[1], C.shape[0]
    if D.shape == (1, 1) and D[0, 0] == 0.0 and (q, m) != (1, 1):
        D = np.zeros((q, m))
    if D.shape != (q, m):
        raise ParamError(f"parameter 'D' must be {q}x{m} (outputs x inputs), got {D.shape[0]}x{D.shape[1]}")
    for k, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise ParamError(f"parameter '{k}' must contain finite numbers")
    x0 = np.atleast_1d(np.asarray(values["x0"], dtype=float)).ravel()
    if x0.size not in (1, n):
        raise ParamError(f"parameter 'x0' must be a scalar or have {n} elements (one per state), got {x0.size}")
    return A.copy(), B.copy(), C.copy(), D.copy()


#: positions in the packed state-space parameters: the sizes, the feedthrough flag, then A
SS_N, SS_M, SS_Q, SS_FEEDTHROUGH, SS_A = range(5)


def ss_pack(A, B, C, D) -> np.ndarray:
    """``[n, m, q, feedthrough, A, B, C, D]`` (matrices row-major) as the state-space kernels read
    it (positions ``SS_N`` … ``SS_A``)."""
    n, m, q = A.shape[0], B.shape[1], C.shape[0]
    ft = 1.0 if np.any(D != 0.0) else 0.0
    return np.concatenate([[n, m, q, ft], A.ravel(), B.ravel(), C.ravel(), D.ravel()]).astype(float)


# -- kernels shared by several block types --------------------------------------------------------


def copy_input(t, x, z, u, p, y):
    """Output kernel y = u (the leading y.size elements of the inputs): mux, demux, zero-order hold."""
    for i in range(y.size):
        y[i] = u[i]


def copy_state(t, x, z, u, p, y):
    """Output kernel y = z (the leading y.size discrete states): unit delay, SOGI-style filters."""
    for i in range(y.size):
        y[i] = z[i]


def copy_input_to_state(t, x, z, u, p, y):
    """Update kernel z = u (the leading z.size elements of the inputs): unit delay, rate transition."""
    for i in range(z.size):
        z[i] = u[i]


def port_offsets(ports: dict, *names: str) -> tuple[int, ...]:
    """The positions of ports ``names`` in the concatenated ``u`` (or ``y``) of a block whose
    ports are ``ports`` (name -> :class:`~blocksim.block.In` or :class:`~blocksim.block.Out`, in
    declaration order), for the kernels to index by name. Every port before a named one must
    have a fixed (int) width, so that its offset is a constant."""
    offsets: dict[str, int] = {}
    pos: int | None = 0
    for pname, port in ports.items():
        offsets[pname] = pos
        pos = pos + port.width if pos is not None and isinstance(port.width, int) else None
    out = []
    for name in names:
        if offsets.get(name) is None:
            raise ValueError(f"port '{name}' has no constant offset (unknown, or after a port of variable width)")
        out.append(offsets[name])
    return tuple(out)
