"""``most``/``least`` (texfuse._kernels): the max/min of two numbers that kernels write in place.

They must give what Python's and numba's own max/min give, the same value and the same type, on
the cases where an order is not obvious: NaN either side, signed zeros, infinities and mixed types
(the kernels' results are bit for bit those of the max/min they replaced).
"""

import itertools
import math

import numba
import numpy as np

from texfuse._kernels import least, most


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
