"""numba helpers for the generated schedules."""
from __future__ import annotations

import os

from numba import types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

_ARRAY = types.Array(types.float64, 1, "C")


@intrinsic
def view(typingctx, base, start, n):
    """``view(base, start, n)``: a length-``n`` float64 array at element ``start`` of the buffer
    at address ``base``.

    It carries no reference count (like ``numba.carray``), so a schedule segment can make the
    views its kernels need on every call for the price of a pointer addition; the caller keeps
    the buffer alive. An intrinsic rather than a jitted helper: numba's inlining of a helper
    at hundreds of call sites would cost seconds of compile time."""
    sig = _ARRAY(base, start, n)

    def codegen(context, builder, signature, args):
        address, off, length = args
        intp = context.get_value_type(types.intp)
        ptr_type = context.get_value_type(types.CPointer(types.float64))
        data = builder.gep(builder.inttoptr(address, ptr_type), [builder.sext(off, intp)
                                                                  if off.type != intp else off])
        length = builder.sext(length, intp) if length.type != intp else length
        ary = make_array(_ARRAY)(context, builder)
        itemsize = context.get_constant(types.intp, 8)
        populate_array(ary, data=data, shape=[length], strides=[itemsize], itemsize=itemsize, meminfo=None)
        return ary._getvalue()

    return sig, codegen


def enable_noalias() -> bool:
    """Let ``njit(noalias=True)`` set numba's internal ``noalias`` compiler flag (LLVM ``noalias``
    on the array arguments), which numba has but does not expose as a decorator option.

    With it, LLVM knows that the log array and the state array of a schedule do not overlap,
    so it keeps the states in registers from step to step even though each step stores into
    the log (without it every log store forces the states through memory). Returns False, and
    the schedules are compiled without the flag, where this numba's internals differ
    (or with ``BLOCKSIM_NOALIAS=0``)."""
    if os.environ.get("BLOCKSIM_NOALIAS", "1") == "0":
        return False
    try:   # numba's internals, imported here so that a numba without them only loses the flag
        from numba.core import cpu
        from numba.core.compiler import Flags
        from numba.core.options import TargetOptions
        if "noalias" not in Flags.options:
            return False
        if not isinstance(getattr(cpu.CPUTargetOptions, "noalias", None), TargetOptions.Mapping):
            cpu.CPUTargetOptions.noalias = TargetOptions.Mapping("noalias")
        return True
    except Exception:  # noqa: BLE001 - any difference in numba's internals: go without
        return False


NOALIAS = enable_noalias()


def _unswitch_threshold() -> int:
    value = os.environ.get("BLOCKSIM_UNSWITCH_THRESHOLD", "500")
    try:
        return max(int(value), 0)
    except ValueError:
        raise ValueError(f"BLOCKSIM_UNSWITCH_THRESHOLD must be an integer, got {value!r}") from None


def raise_unswitch_threshold() -> int:
    """Let LLVM unswitch larger loops: a schedule's step loop holds many branches on parameters
    (a PID's ``kd != 0``, an anti-windup mode) that never change during a run; unswitched, each
    runs once per chunk instead of once per step. LLVM's default size limit (50) keeps the
    logged step loop, which is larger than the unlogged one, from being unswitched, and the
    logged loop then ran at half the speed of the unlogged one. Process-wide (an LLVM option);
    ``BLOCKSIM_UNSWITCH_THRESHOLD=0`` leaves LLVM's default. Returns the threshold in use."""
    global _UNSWITCH
    if _UNSWITCH is None:
        value = _unswitch_threshold()
        if value:
            import llvmlite.binding as llvm   # here: only when an option is set (numba brings it)
            llvm.set_option("blocksim", f"-unswitch-threshold={value}")
        _UNSWITCH = value
    return _UNSWITCH


_UNSWITCH: int | None = None
