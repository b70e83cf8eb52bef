"""numba helpers for the generated schedules."""
from __future__ import annotations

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
