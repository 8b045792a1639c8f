"""A branch hint for the contact law's rare cases (a numba intrinsic).

Left to itself, LLVM turns a short conditional block into straight-line code: both sides
are computed and a select picks the result. For the Coulomb cap that put its square root
and division on the dependency chain of every contact, although few contacts slide (with
kinetic friction only, the dashpot alone rarely reaches mu |F_n|). `unlikely` marks such a
condition with ``llvm.expect``, so it stays a branch that the processor predicts and skips.
It changes no arithmetic, only the code layout (the results are the same to the bit).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def unlikely(typingctx, cond):
    """``cond`` (a bool), with the hint that it is almost always False."""
    if not isinstance(cond, types.Boolean):
        return None

    def codegen(context, builder, sig, args):
        bit = ir.IntType(1)
        expect = cgutils.get_or_insert_function(builder.module, ir.FunctionType(bit, [bit, bit]),
                                                "llvm.expect.i1")
        return builder.call(expect, [args[0], ir.Constant(bit, 0)])

    return types.boolean(cond), codegen
