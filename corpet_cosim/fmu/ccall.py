"""FMI 2.0 Co-Simulation stepping functions called from compiled code by address.

numba calls these intrinsics as C calls through a function pointer given as an integer
(``fmu.plant.DirectHandles.functions``): no ctypes object is unboxed per call and the
compiled caller stays cacheable (the address is an argument, not a constant). Pointer
arguments (component, value references, values) are addresses too.

    fmi2_reals(function, component, vr, n, values) -> status    # fmi2SetReal / fmi2GetReal
    fmi2_do_step(function, component, t, h, no_set_prior) -> status
    load_f64(address, k) -> float; store_f64(address, k, value); store_i32(address, value)

The last three read and write the plant's value buffers (and the call tracker's fields)
by address, so a compiled caller needs no array object for them.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_I8P = ir.IntType(8).as_pointer()
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)


@intrinsic
def fmi2_reals(typingctx: Any, function: Any, component: Any, vr: Any, n: Any, values: Any) -> Any:
    """``fmi2Status f(fmi2Component, const fmi2ValueReference*, size_t, fmi2Real*)``."""
    sig = types.int32(types.uint64, types.uint64, types.uint64, types.int64, types.uint64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn, comp, refs, count, vals = args
        fnty = ir.FunctionType(_I32, [_I8P, _I8P, _I64, _I8P])
        target = builder.inttoptr(fn, fnty.as_pointer())
        call_args = [
            builder.inttoptr(comp, _I8P),
            builder.inttoptr(refs, _I8P),
            count,
            builder.inttoptr(vals, _I8P),
        ]
        return builder.call(target, call_args)

    return sig, codegen


@intrinsic
def fmi2_do_step(typingctx: Any, function: Any, component: Any, t: Any, h: Any, flag: Any) -> Any:
    """``fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real h, fmi2Boolean)``."""
    sig = types.int32(types.uint64, types.uint64, types.float64, types.float64, types.int32)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn, comp, time, step, no_set_prior = args
        fnty = ir.FunctionType(_I32, [_I8P, ir.DoubleType(), ir.DoubleType(), _I32])
        target = builder.inttoptr(fn, fnty.as_pointer())
        return builder.call(target, [builder.inttoptr(comp, _I8P), time, step, no_set_prior])

    return sig, codegen


@intrinsic
def load_f64(typingctx: Any, address: Any, index: Any) -> Any:
    """``((double*) address)[index]``: a plant's output buffer read by its address."""
    sig = types.float64(types.uint64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        base, k = args
        ptr = builder.gep(builder.inttoptr(base, ir.DoubleType().as_pointer()), [k])
        return builder.load(ptr)

    return sig, codegen


@intrinsic
def store_f64(typingctx: Any, address: Any, index: Any, value: Any) -> Any:
    """``((double*) address)[index] = value``: a plant's input buffer (or the call tracker's
    time) written by its address."""
    sig = types.void(types.uint64, types.int64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        base, k, v = args
        builder.store(v, builder.gep(builder.inttoptr(base, ir.DoubleType().as_pointer()), [k]))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def store_i32(typingctx: Any, address: Any, value: Any) -> Any:
    """``*(int32_t*) address = value``: the call tracker's slot written by its address."""
    sig = types.void(types.uint64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        base, v = args
        builder.store(builder.trunc(v, _I32), builder.inttoptr(base, _I32.as_pointer()))
        return context.get_dummy_value()

    return sig, codegen
