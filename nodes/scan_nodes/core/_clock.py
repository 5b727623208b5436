"""A monotonic wall clock for compiled code (private): ``monotonic_ns()`` inside numba kernels.

numba has no ``time.perf_counter``; the closed loop's kernel still records each solve's wall time,
as the controller node does. :func:`monotonic_ns` calls the C library's ``clock_gettime`` on
``time.CLOCK_MONOTONIC`` (the clock behind ``time.perf_counter`` on Linux). The call is emitted by
symbol name, so a kernel using it stays cacheable (a ctypes function pointer would not).
"""

from __future__ import annotations

import time

_CLOCK_ID = time.CLOCK_MONOTONIC
_NS_PER_S = 1_000_000_000

try:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def monotonic_ns(typingctx):
        """Nanoseconds of the monotonic clock (int64), from compiled code only."""

        def codegen(context, builder, signature, args):
            i64 = ir.IntType(64)
            timespec = ir.LiteralStructType([i64, i64])  # struct timespec {time_t tv_sec; long tv_nsec;}
            fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(32), timespec.as_pointer()])
            clock_gettime = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
            now = cgutils.alloca_once(builder, timespec)
            builder.call(clock_gettime, [ir.Constant(ir.IntType(32), _CLOCK_ID), now])
            seconds = builder.load(cgutils.gep_inbounds(builder, now, 0, 0))
            nanoseconds = builder.load(cgutils.gep_inbounds(builder, now, 0, 1))
            return builder.add(builder.mul(seconds, ir.Constant(i64, _NS_PER_S)), nanoseconds)

        return types.int64(), codegen

except ImportError:  # pragma: no cover - numba is a locked dependency; the kernels then run as Python

    def monotonic_ns() -> int:  # type: ignore[misc]  # stands in for the numba intrinsic above, a different type
        return time.clock_gettime_ns(_CLOCK_ID)
