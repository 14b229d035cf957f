"""Arrays handed to the kernels without reference counting.

numba counts references to every array it holds: passing an array to a function,
binding it to a variable (also when a function is inlined), reading it out of a record
or unpacking a record each increments and later decrements a counter, with an atomic
instruction. An attempt touches some thirty arrays (the spheres, the cell list, the
region, the neighbour buffers and their scratch tables) through records, so these counts
took about half of the CPU time of a small pack (``perf`` on the 15 r̄ peer pack: 45-50 %
of the samples in ``NRT_incref``/``NRT_decref``).

:func:`borrow` gives views of arrays (alone or anywhere in a tuple, nested tuples
included) without a memory-info pointer, for which numba's reference counting does
nothing (it tests the pointer for NULL). The kernels called from Python
(``_kernels._grow_call``, ``_attempt_call``, ``_is_free_call``, ``_edges._edges_call``)
borrow their records' arrays once per call. That is safe because the caller holds every
array for the whole call and no kernel keeps one beyond it; an array a kernel allocates
is counted as usual. The attempt, the front search and their helpers go further: they are
compiled without numba's runtime (``_nrt=False``) and count nothing at all -- even on
borrowed arrays the counting calls (a test for NULL each) had cost 12-15 % of a pack.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _borrowed(context, builder, ty, val):
    """LLVM value ``val`` of numba type ``ty`` with every array's meminfo and parent
    pointers set to NULL (tuples member by member)."""
    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, val)
        dst = context.make_array(ty)(context, builder)
        for field in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(dst, field, getattr(src, field))
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        return dst._getvalue()
    if isinstance(ty, types.BaseTuple):
        out = val
        for k, member in enumerate(ty.types):
            out = builder.insert_value(
                out, _borrowed(context, builder, member, builder.extract_value(val, k)), k)
        return out
    return val


@intrinsic
def borrow(typingctx, x):
    """``x`` (an array or a tuple) with its arrays replaced by uncounted views of the same
    data, shape and strides; valid while the original arrays are alive."""
    if not isinstance(x, (types.Array, types.BaseTuple)):
        return None

    def codegen(context, builder, sig, args):
        return _borrowed(context, builder, sig.args[0], args[0])

    return x(x), codegen
