"""Numba kernels, one module per pipeline stage that needs one.

Kernels never validate, never allocate their main output and never print: the
public wrappers in the stage modules do that. All JIT flags live here.
"""

import numba

#: serial kernels
ngjit = numba.njit(nogil=True, cache=True)
#: kernels with a ``numba.prange`` loop
parjit = numba.njit(nogil=True, cache=True, parallel=True)
