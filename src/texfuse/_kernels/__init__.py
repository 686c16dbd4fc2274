"""Numba kernels, one module per pipeline stage that needs one.

Kernels never validate, never allocate their main output and never print: the
public wrappers in the stage modules do that. All JIT flags live here. There
are no ``parallel=True`` kernels: kernels work on a range of rows, faces or
bands and release the GIL, and ``texfuse._threads`` runs them on one shared
thread pool (faster to compile, and robust to a busy machine).
"""

import numba

# Flags that shorten the compile (a cold run compiles every kernel) without changing a result:
# - ``error_model="numpy"``: a division by zero gives inf/nan (or 0 for integers) as in NumPy, with no
#   exception path after every division. The kernels never divide by zero (the wrappers check their
#   inputs), so the results are the same bits; the compile is about 10 % shorter.
# - ``no_cfunc_wrapper``: numba would also build a C-callable wrapper of every kernel, which only
#   ``numba.cfunc`` and first-class function values use.
# - ``no_cpython_wrapper`` (helpers only): a helper is called from kernels, never from Python, so it
#   needs no wrapper that unboxes Python objects. Together about 20 % less compile time.
_FAST_COMPILE = dict(nogil=True, cache=True, error_model="numpy", no_cfunc_wrapper=True)

#: serial kernels
ngjit = numba.njit(**_FAST_COMPILE)
#: small helpers called from other kernels with arrays: no reference counting (it costs an atomic
#: operation per call); they must not allocate
leafjit = numba.njit(**_FAST_COMPILE, _nrt=False, no_cpython_wrapper=True)
#: helpers whose code numba writes into the calling kernel before typing (``inline="always"``);
#: they must call no other helper (that call would stay a call)
inlined = numba.njit(inline="always", error_model="numpy", no_cfunc_wrapper=True, no_cpython_wrapper=True)
#: helpers LLVM always inlines into the calling kernel (``forceinline``), their arrays not reference
#: counted (``_nrt=False``): they must not allocate
llvm_inlined = numba.njit(**_FAST_COMPILE, _nrt=False, forceinline=True, no_cpython_wrapper=True)
