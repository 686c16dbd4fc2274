"""Numba kernels, one module per pipeline stage that needs one.

Kernels never validate, never allocate their main output and never print: the
public wrappers in the stage modules do that. All JIT flags live here. There
are no ``parallel=True`` kernels: kernels work on a range of rows, faces or
bands and release the GIL, and ``texfuse._threads`` runs them on one shared
thread pool (faster to compile, and robust to a busy machine).
"""

import numba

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
#: helpers whose code numba writes into the calling kernel before typing (``inline="always"``);
#: they must call no other helper (that call would stay a call)
inlined = numba.njit(inline="always", error_model="numpy", no_cfunc_wrapper=True, no_cpython_wrapper=True)
#: helpers LLVM always inlines into the calling kernel (``forceinline``), their arrays not reference
#: counted (``_nrt=False``): they must not allocate
llvm_inlined = numba.njit(**_FAST_COMPILE, _nrt=False, forceinline=True, no_cpython_wrapper=True)
