"""LAPACK Cholesky (dpotrf / dpotrs, lower triangle) callable from numba code.

The same LAPACK routines as ``scipy.linalg.lapack.dpotrf`` / ``dpotrs`` (scipy's own
LAPACK, reached through ``scipy.linalg.cython_lapack``), so a factor or solve made here
is bitwise the one scipy's wrappers make on the same array (tested). For compiled loops
that factorise every iteration (``sdrepro.engine``'s multi-step AB4 loop) without a
return to Python per solve.

How: each routine's address in ``scipy.linalg.cython_lapack`` is registered with LLVM
under a symbol name of this module at import (``llvmlite.binding.add_symbol``); the
compiled code calls that symbol *by name*, so numba's on-disk cache holds no address of
this process and a cached function is valid in the next one (the way numba binds its own
LAPACK helpers). Arguments are passed as pointers to array data (Fortran calling
convention; ``int`` is 32-bit, scipy's LP64 ``cython_lapack``).

With numba's JIT disabled (``NUMBA_DISABLE_JIT=1``) :func:`dpotrf_lower` and
:func:`dpotrs_lower` are plain Python calling scipy's wrappers in place (the same
routines).
"""
from __future__ import annotations

import llvmlite.binding as ll
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import get_cython_function_address, intrinsic, overload
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

#: LLVM symbol under which each ``scipy.linalg.cython_lapack`` routine is registered
SYMBOLS = {"dpotrf": "sdrepro_cython_lapack_dpotrf", "dpotrs": "sdrepro_cython_lapack_dpotrs"}
#: pointer arguments of each routine (Fortran order of the LAPACK interface)
_NARGS = {"dpotrf": 5, "dpotrs": 8}

for _name, _sym in SYMBOLS.items():
    ll.add_symbol(_sym, get_cython_function_address("scipy.linalg.cython_lapack", _name))


def _pointer_call(routine):
    """An intrinsic ``call(args)``: ``routine(&args[0][0], &args[1][0], ...)`` for a tuple of arrays."""
    symbol, nargs = SYMBOLS[routine], _NARGS[routine]

    @intrinsic
    def call(typingctx, args):
        if not (isinstance(args, types.BaseTuple) and len(args) == nargs
                and all(isinstance(t, types.Array) for t in args)):
            return None

        def codegen(context, builder, signature, llargs):
            i8p = ir.IntType(8).as_pointer()
            tup = llargs[0]
            ptrs = []
            for k, ty in enumerate(args):
                ary = context.make_array(ty)(context, builder, builder.extract_value(tup, k))
                ptrs.append(builder.bitcast(ary.data, i8p))
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p] * nargs),
                                                symbol)
            builder.call(fn, ptrs)
            return context.get_dummy_value()

        return types.void(args), codegen

    return call


_call_dpotrf = _pointer_call("dpotrf")
_call_dpotrs = _pointer_call("dpotrs")



def _check_factor_layout(what, a):
    if a.dtype != np.float64 or a.ndim != 2 or a.shape[0] != a.shape[1] or not a.flags.f_contiguous:
        raise ValueError(f"{what}: the matrix must be square, Fortran-ordered float64")


def dpotrf_lower(a) -> int:
    """Factorise the SPD ``a`` (m, m, Fortran order, float64) in place: its lower triangle
    becomes L with ``a = L L^T`` (the upper triangle is left as it was, scipy's ``clean=0``).
    Returns LAPACK's ``info`` (0: done; k > 0: the leading k x k minor is not positive definite)."""
    _check_factor_layout("dpotrf_lower", a)
    _, info = _dpotrf(a, lower=1, clean=0, overwrite_a=1)
    return int(info)


def dpotrs_lower(c, b) -> int:
    """Solve ``L L^T x = b`` in place (``b`` (m,) float64 becomes x) with the factor ``c`` of
    :func:`dpotrf_lower` (Fortran order). Returns LAPACK's ``info``."""
    _check_factor_layout("dpotrs_lower", c)
    if b.dtype != np.float64 or b.shape != (c.shape[0],) or not b.flags.c_contiguous:
        raise ValueError("dpotrs_lower: b must be contiguous float64 of the factor's size")
    x, info = _dpotrs(c, b, lower=1, overwrite_b=1)
    if x is not b:
        b[:] = x
    return int(info)


@overload(dpotrf_lower, jit_options={"cache": True})
def _dpotrf_lower_nb(a):
    def impl(a):
        m = a.shape[0]
        if a.shape[1] != m or (m > 1 and a.strides[1] != 8 * m) or a.strides[0] != 8:
            raise ValueError("dpotrf_lower: the matrix must be square, Fortran-ordered float64")
        uplo = np.empty(1, np.uint8)
        uplo[0] = 76  # "L"
        iw = np.empty(3, np.int32)  # n, lda, info
        iw[0] = m
        iw[1] = max(m, 1)
        iw[2] = 0
        _call_dpotrf((uplo, iw[0:1], a, iw[1:2], iw[2:3]))
        return int(iw[2])

    return impl


@overload(dpotrs_lower, jit_options={"cache": True})
def _dpotrs_lower_nb(c, b):
    def impl(c, b):
        m = c.shape[0]
        if (c.shape[1] != m or (m > 1 and c.strides[1] != 8 * m) or c.strides[0] != 8
                or b.shape[0] != m or b.strides[0] != 8):
            raise ValueError("dpotrs_lower: the factor must be square, Fortran-ordered float64 "
                             "and b contiguous of its size")
        uplo = np.empty(1, np.uint8)
        uplo[0] = 76  # "L"
        iw = np.empty(5, np.int32)  # n, nrhs, lda, ldb, info
        iw[0] = m
        iw[1] = 1
        iw[2] = max(m, 1)
        iw[3] = max(m, 1)
        iw[4] = 0
        _call_dpotrs((uplo, iw[0:1], iw[1:2], c, iw[2:3], b, iw[3:4], iw[4:5]))
        return int(iw[4])

    return impl


@njit(cache=True)
def _factor_solve_nb(a, b):
    """dpotrf then dpotrs in one compiled call (for the tests of this module)."""
    info = dpotrf_lower(a)
    if info != 0:
        return info
    return dpotrs_lower(a, b)
