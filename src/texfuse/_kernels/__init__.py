"""Numba kernels, one module per pipeline stage that needs one.

Kernels never validate, never allocate their main output and never print: the
public wrappers in the stage modules do that. All JIT flags live here. There
are no ``parallel=True`` kernels: kernels work on a range of rows, faces or
bands and release the GIL, and ``texfuse._threads`` runs them on one shared
thread pool (faster to compile, and robust to a busy machine).
"""

import numba

#: serial kernels
ngjit = numba.njit(nogil=True, cache=True)
#: small helpers called from other kernels with arrays: no reference counting (it costs an atomic
#: operation per call); they must not allocate
leafjit = numba.njit(nogil=True, cache=True, _nrt=False)
#: helpers whose code numba writes into the calling kernel before typing (``inline="always"``);
#: they must call no other helper (that call would stay a call)
inlined = numba.njit(inline="always")
#: helpers LLVM always inlines into the calling kernel (``forceinline``), their arrays not reference
#: counted (``_nrt=False``): they must not allocate
llvm_inlined = numba.njit(nogil=True, cache=True, _nrt=False, forceinline=True)
