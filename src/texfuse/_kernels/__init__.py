"""Numba kernels, one module per pipeline stage that needs one.

Kernels never validate, never allocate their main output and never print: the
public wrappers in the stage modules do that. All JIT flags live here. There
are no ``parallel=True`` kernels: kernels work on a range of rows, faces or
bands and release the GIL, and ``texfuse._threads`` runs them on one shared
thread pool (faster to compile, and robust to a busy machine).
"""

import operator

import numba
import numba.core.cgutils
import numba.core.typing
import numba.extending
import numpy as np

# Flags that shorten the compile (a first run compiles every kernel) and change no result:
# - ``error_model="numpy"``: a division by zero gives inf or nan (0 for integers), as in NumPy, and
#   numba emits no exception path after each division. A kernel that divided by zero used to raise
#   ZeroDivisionError (a traceback): none does on any tested input, so the results are the same bits
#   (the fusion, mapping and render goldens, and the exactness tests).
# - ``no_cfunc_wrapper``: numba would also build a C-callable wrapper of every kernel, which only
#   ``numba.cfunc`` and first-class function values use.
# - ``no_cpython_wrapper``, on the helpers and on the kernels only other kernels call: nothing unboxes
#   Python objects for them (tests call them from kernels of their own).
# In all, about 8 % less compile time for the demo (single process, paired runs).
_FAST_COMPILE = dict(nogil=True, cache=True, error_model="numpy", no_cfunc_wrapper=True)

#: serial kernels
ngjit = numba.njit(**_FAST_COMPILE)
#: helpers, and row kernels, that only other kernels call: no Python wrapper, and no reference counting
#: of their arrays (it costs an atomic operation per call); they must not allocate
leafjit = numba.njit(**_FAST_COMPILE, _nrt=False, no_cpython_wrapper=True)
#: helpers whose code numba writes into the calling kernel before typing (``inline="always"``): no
#: function of their own to compile, optimise and link. But numba reads the helper's bytecode anew at
#: every call site (about 0.1 s a site for the scan's _nearest), and the kernel can come out slower (the
#: scan's row helpers inlined so lost their vector loop: 2.3 x slower). So each use was timed, compile
#: (``bench/compile.py``) and run (``bench/fusion.py``, ``bench/render.py``); a helper called from
#: several sites is ``llvm_inlined``
inlined = numba.njit(inline="always", error_model="numpy", no_cfunc_wrapper=True, no_cpython_wrapper=True)
#: helpers LLVM always inlines into the calling kernel (``forceinline``), their arrays not reference
#: counted (``_nrt=False``): they must not allocate
llvm_inlined = numba.njit(**_FAST_COMPILE, _nrt=False, forceinline=True, no_cpython_wrapper=True)


def _larger_or_smaller(context, builder, sig, args, op):
    """The code of ``most``/``least``: numba's own max/min of two numbers (``do_minmax``), written in place."""
    a, b = sig.args
    ty = sig.return_type
    x = context.cast(builder, args[0], a, ty)
    y = context.cast(builder, args[1], b, ty)
    pred = context.get_function(op, numba.core.typing.signature(numba.types.boolean, ty, ty))(builder, (y, x))
    return builder.select(pred, y, x)


def _two_numbers(typingctx, a, b):
    """The type of ``most(a, b)``/``least(a, b)``: the two unified, as max/min type it; None if not numbers."""
    numbers = (numba.types.Number, numba.types.Boolean)
    if isinstance(a, numbers) and isinstance(b, numbers):
        return typingctx.unify_types(a, b)
    return None


@numba.extending.intrinsic
def most(typingctx, a, b):
    """``max(a, b)`` of two numbers, the same bits: ``b`` if ``b > a`` else ``a``, in their unified type.

    numba compiles its max/min builtins as functions of their own, once per
    argument types and flags (about 25 ms each, some 40 of them in a first
    run); this is written into the calling kernel instead. Nest it for more
    numbers: ``max(a, b, c)`` is ``most(most(a, b), c)``.
    """
    ty = _two_numbers(typingctx, a, b)
    if ty is not None:
        return ty(a, b), lambda context, builder, sig, args: _larger_or_smaller(context, builder, sig, args,
                                                                               operator.gt)


@numba.extending.intrinsic
def least(typingctx, a, b):
    """``min(a, b)`` of two numbers, the same bits: ``b`` if ``b < a`` else ``a`` (see ``most``)."""
    ty = _two_numbers(typingctx, a, b)
    if ty is not None:
        return ty(a, b), lambda context, builder, sig, args: _larger_or_smaller(context, builder, sig, args,
                                                                               operator.lt)


try:  # numba's own code for np.empty (private; another numba without it: np.empty itself, below)
    from numba.core.typing.npydecl import parse_dtype as _parse_dtype, parse_shape as _parse_ndim
    from numba.np.arrayobj import _empty_nd_impl, _parse_shape
except ImportError:  # pragma: no cover - numba 0.68 has them
    _empty_nd_impl = None


@numba.extending.intrinsic
def empty(typingctx, shape, dtype):
    """``np.empty(shape, dtype)``, the same array, its allocation written into the calling kernel.

    numba compiles np.empty's implementation as a function of its own, once
    per shape type and dtype (17 of them in a first run; 10-45 ms each, the
    larger figure with costs of the process's first use counted in); this
    writes the code that function holds (``numpy_empty_nd``) in place.
    ``dtype`` is always given, a NumPy scalar type (``np.float64``).
    """
    nb_dtype, ndim = _parse_dtype(dtype), _parse_ndim(shape)
    if nb_dtype is None or ndim is None:
        return None
    array = numba.types.Array(nb_dtype, ndim, "C")

    def codegen(context, builder, sig, args):
        shapes = _parse_shape(context, builder, sig.args[0], args[0])
        return _empty_nd_impl(context, builder, sig.return_type, shapes)._getvalue()

    return array(shape, dtype), codegen


try:  # numba's own array structure (private; another numba without it: ndarray.view, below)
    from numba.core.imputils import impl_ret_borrowed as _borrowed
    from numba.np.arrayobj import make_array as _make_array, populate_array as _populate_array
except ImportError:  # pragma: no cover - numba 0.68 has them
    _populate_array = None


@numba.extending.intrinsic
def as_bytes(typingctx, words):
    """``words.view(np.uint8)`` of a writeable 1-D C-contiguous array: the same memory, one element per byte.

    numba's ``view`` calls a check that the view is allowed, compiled as a
    function of its own (``ol_compatible_view``, 0.25 s in a first run); a
    1-D C-contiguous array always allows this one, so it is written in place.
    """
    if not (isinstance(words, numba.types.Array) and words.ndim == 1 and words.layout == "C" and words.mutable):
        return None
    out = numba.types.Array(numba.types.uint8, 1, "C")
    width = words.dtype.bitwidth // 8

    def codegen(context, builder, sig, args):
        src = _make_array(sig.args[0])(context, builder, args[0])
        dst = _make_array(sig.return_type)(context, builder)
        one = context.get_constant(numba.types.intp, 1)
        n = builder.mul(builder.extract_value(src.shape, 0), context.get_constant(numba.types.intp, width))
        _populate_array(dst, data=builder.bitcast(src.data, dst.data.type),
                        shape=numba.core.cgutils.pack_array(builder, [n]),
                        strides=numba.core.cgutils.pack_array(builder, [one]),
                        itemsize=one, meminfo=src.meminfo, parent=src.parent)
        return _borrowed(context, builder, sig.return_type, dst._getvalue())

    return out(words), codegen


def _view_as_bytes(words):
    return words.view(np.uint8)


if _empty_nd_impl is None:  # pragma: no cover
    empty = np.empty  # noqa: F811

if _populate_array is None:  # pragma: no cover
    as_bytes = numba.njit(_view_as_bytes)  # noqa: F811

if numba.config.DISABLE_JIT:  # the kernels run as plain Python (the coverage pass of .ci/run)
    empty = np.empty  # noqa: F811
    as_bytes = _view_as_bytes  # noqa: F811

    def most(a, b):  # noqa: F811 - Python's max of two
        return b if b > a else a

    def least(a, b):  # noqa: F811 - Python's min of two
        return b if b < a else a
