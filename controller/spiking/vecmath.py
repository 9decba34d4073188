"""Vector exp and log for the numba kernels, through glibc's vector math library (libmvec).

numba compiles math.exp / math.log to scalar libm calls: with no vector math library in its LLVM, a loop
over them does not vectorise, and in the IFA kernel they are most of the cost of a step. glibc ships
libmvec, the vector variants of libm (`_ZGVdN4v_exp` is exp on four doubles with AVX2, within 4 ulp),
which any program on glibc can link. `exp4(x, y, i)` / `log4(x, y, i)` compute y[i:i+4] from x[i:i+4]
with one such call, emitted as an LLVM call inside the compiled kernel (`expm1_4` likewise; `exp8`:
eight lanes with AVX-512, used by `vexp` for whole arrays). Where libmvec or AVX2 is missing
(musl, macOS, an old CPU) they fall back to four scalar calls, so the kernels run everywhere and only get
slower. `HAVE_LIBMVEC` (and `HAVE_EXPM1`, `HAVE_AVX512`) say which one is in use.
"""
from __future__ import annotations

import ctypes.util
import math

import llvmlite.binding as llvm
import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_EXP, _LOG = "_ZGVdN4v_exp", "_ZGVdN4v_log"   # x86-64 vector ABI names: AVX2 ('d'), unmasked, 4 lanes
_EXP8 = "_ZGVeN8v_exp"                         # AVX-512 ('e'), 8 lanes, for long arrays (vexp)
_EXPM1 = "_ZGVdN4v_expm1"                      # glibc >= 2.35


def _load_libmvec() -> bool:
    """True if libmvec's AVX2 exp and log can be called from JIT-compiled code on this CPU."""
    try:
        features = llvm.get_host_cpu_features()
        if not (features.get("avx2") and features.get("fma")):
            return False
        name = ctypes.util.find_library("mvec")
        if name is None:
            return False
        llvm.load_library_permanently(name)
        return bool(llvm.address_of_symbol(_EXP)) and bool(llvm.address_of_symbol(_LOG))
    except Exception:   # any platform where this does not hold simply uses the scalar fallback
        return False


HAVE_LIBMVEC = _load_libmvec()
HAVE_EXPM1 = HAVE_LIBMVEC and bool(llvm.address_of_symbol(_EXPM1))
HAVE_AVX512 = HAVE_LIBMVEC and bool(llvm.get_host_cpu_features().get("avx512f")) and \
    bool(llvm.address_of_symbol(_EXP8))


def _codegen(symbol: str, lanes: int = 4):
    def codegen(context, builder, signature, args):
        xa = context.make_array(signature.args[0])(context, builder, args[0])
        ya = context.make_array(signature.args[1])(context, builder, args[1])
        vec = ir.VectorType(ir.DoubleType(), lanes)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vec, [vec]), symbol)
        src = builder.bitcast(builder.gep(xa.data, [args[2]]), vec.as_pointer())
        dst = builder.bitcast(builder.gep(ya.data, [args[2]]), vec.as_pointer())
        builder.store(builder.call(fn, [builder.load(src, align=8)]), dst, align=8)
        return context.get_dummy_value()
    return codegen


@intrinsic
def _exp4_mvec(typingctx, x, y, i):
    return types.void(x, y, i), _codegen(_EXP)


@intrinsic
def _log4_mvec(typingctx, x, y, i):
    return types.void(x, y, i), _codegen(_LOG)


@intrinsic
def _expm1_4_mvec(typingctx, x, y, i):
    return types.void(x, y, i), _codegen(_EXPM1)


@intrinsic
def _exp8_mvec(typingctx, x, y, i):
    return types.void(x, y, i), _codegen(_EXP8, 8)


@numba.njit(inline="always")
def _exp4_scalar(x, y, i):
    for u in range(4):
        y[i + u] = math.exp(x[i + u])


@numba.njit(inline="always")
def _log4_scalar(x, y, i):
    for u in range(4):
        y[i + u] = math.log(x[i + u])


@numba.njit(inline="always")
def _expm1_4_scalar(x, y, i):
    for u in range(4):
        y[i + u] = math.expm1(x[i + u])


@numba.njit(inline="always")
def _exp8_pairs(x, y, i):
    exp4(x, y, i)
    exp4(x, y, i + 4)


# y[i:i+4] = exp(x[i:i+4]) / log(x[i:i+4]); x, y contiguous 1-D float64 arrays with i + 4 <= size
exp4 = _exp4_mvec if HAVE_LIBMVEC else _exp4_scalar
log4 = _log4_mvec if HAVE_LIBMVEC else _log4_scalar
expm1_4 = _expm1_4_mvec if HAVE_EXPM1 else _expm1_4_scalar
exp8 = _exp8_mvec if HAVE_AVX512 else _exp8_pairs


@numba.njit(cache=True, error_model="numpy")
def vexp(x, y):
    """y = exp(x) for contiguous 1-D float64 arrays of the same size (y may be x)."""
    n = x.size
    i = 0
    while i + 8 <= n:
        exp8(x, y, i)
        i += 8
    while i < n:
        y[i] = math.exp(x[i])
        i += 1
