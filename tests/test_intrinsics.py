"""The intrinsics of texfuse._kernels: code numba would compile as functions of their own, written in place.

``most``/``least``, the max/min of two numbers, must give what Python's and numba's own max/min give, the same value and the same type, on
the cases where an order is not obvious: NaN either side, signed zeros, infinities and mixed types
(the kernels' results are bit for bit those of the max/min they replaced).
"""

import itertools
import math

import numba
import numpy as np
import pytest

from texfuse._kernels import as_bytes, empty, least, most


@numba.njit
def ours(a, b):
    return most(a, b), least(a, b), most(most(a, b), 1.0), least(least(a, b), 1.0)


@numba.njit
def numbas(a, b):
    return max(a, b), min(a, b), max(a, b, 1.0), min(a, b, 1.0)


VALUES = ([np.float64(v) for v in (1.5, -0.0, 0.0, np.nan, np.inf, -np.inf, 2.5)]
          + [np.int64(3), np.int32(-2), np.uint8(7), np.uint64(5), np.float32(1.25), True])


def _same(x, y) -> bool:
    if isinstance(x, float) and math.isnan(x):
        return isinstance(y, float) and math.isnan(y)
    return type(x) is type(y) and x == y and math.copysign(1.0, x) == math.copysign(1.0, y)


def test_most_and_least_give_numbas_max_and_min_bit_for_bit():
    for a, b in itertools.product(VALUES, VALUES):
        mine, theirs = ours(a, b), numbas(a, b)
        assert all(_same(x, y) for x, y in zip(mine, theirs)), (a, b, mine, theirs)


def test_most_and_least_are_pythons_max_and_min_of_two():
    # compiled, or plain Python with NUMBA_DISABLE_JIT=1: the first argument wins unless the second is
    # strictly larger (smaller), as in Python, so NaN first stays and NaN second is passed over
    nan = float("nan")
    assert math.isnan(ours(nan, 1.0)[0]) and ours(1.0, nan)[0] == 1.0
    assert math.isnan(ours(nan, 1.0)[1]) and ours(1.0, nan)[1] == 1.0
    assert math.copysign(1.0, ours(-0.0, 0.0)[0]) == -1.0  # equal: the first one
    assert math.copysign(1.0, ours(0.0, -0.0)[1]) == 1.0
    assert ours(2, 3)[:2] == (3, 2) and ours(3, 2)[:2] == (3, 2)
    for a, b in [(1.5, 2.5), (np.inf, -np.inf), (-3, 7)]:
        assert ours(a, b)[:2] == (max(a, b), min(a, b))


@numba.njit
def empties(n):
    return (empty(n, np.int32), empty((n, 3), np.float64), empty((2, n, 1), np.uint8), empty((n, 0), np.bool_),
            empty(np.int64(n), np.uint64))


def test_empty_gives_np_empty_s_arrays():
    got = empties(5)
    want = [np.empty(5, np.int32), np.empty((5, 3)), np.empty((2, 5, 1), np.uint8), np.empty((5, 0), bool),
            np.empty(5, np.uint64)]
    for a, b in zip(got, want):
        assert (a.shape, a.dtype, a.flags.c_contiguous, a.flags.writeable) == (b.shape, b.dtype, True, True)
    got[1][:] = 7.5  # its own memory: filled, read back
    assert (got[1] == 7.5).all() and got[1].sum() == 7.5 * 15


def test_empty_refuses_a_negative_size_as_np_empty_does():
    with pytest.raises(ValueError, match="negative dimensions"):
        empties(-1)


def compiled(fn, *args):
    """The functions numba compiles for the call ``fn(*args)`` (a lambda by its own name), in order."""
    from numba.core import event

    names = []

    class Listener(event.Listener):
        def on_start(self, ev):
            names.append(ev.data["dispatcher"].py_func.__qualname__)

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", Listener()):
        fn(*args)
    return [name.rsplit(".", 1)[-1] if name.endswith("<lambda>") else name
            for name in names if not name.startswith("_ol_array_allocate")]  # numba's allocator: once a process


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiles")
def test_empty_compiles_no_function_of_its_own_where_np_empty_does():
    ours = numba.njit(lambda n: empty((n, 2), np.int16))
    numpys = numba.njit(lambda n: np.empty((n, 2), np.int16))
    assert compiled(ours, 3) == ["<lambda>"]
    assert compiled(numpys, 3) == ["<lambda>", "ol_np_empty.<locals>.impl"]


@numba.njit
def bytes_of(n):
    words = empty(n, np.uint64)
    words[:] = 0
    view = as_bytes(words)
    view[9] = 5  # byte 1 of word 1
    return words, view


def test_as_bytes_is_the_uint8_view_of_the_same_memory():
    words, view = bytes_of(3)
    assert (view.shape, view.dtype, view.strides, view.flags.c_contiguous) == ((24,), np.uint8, (1,), True)
    assert np.array_equal(view, words.view(np.uint8))
    assert list(words) == [0, int(np.array([0, 5, 0, 0, 0, 0, 0, 0], np.uint8).view(np.uint64)[0]), 0]
    del words  # the view keeps the memory alive
    assert view[9] == 5 and view.sum() == 5


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiles")
def test_as_bytes_compiles_no_function_of_its_own_where_view_does():
    ours = numba.njit(lambda w: as_bytes(w)[0])
    numpys = numba.njit(lambda w: w.view(np.uint8)[0])
    assert compiled(ours, np.zeros(2, np.uint64)) == ["<lambda>"]
    assert compiled(numpys, np.zeros(2, np.uint64)) == ["<lambda>", "ol_compatible_view.<locals>.impl"]
