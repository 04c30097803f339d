"""ordered_matvec adds as a C loop does: from 0.0, one product after the other."""

import numpy as np

from workbench.numerics.ordered import ordered_matvec


def _c_loop(M, v):
    out = []
    for row in M:
        acc = 0.0
        for m, x in zip(row, v):
            acc += m * x  # Python floats: IEEE double, one rounding per operation, no FMA
        out.append(acc)
    return np.array(out)


def test_the_bits_of_a_c_loop():
    rng = np.random.default_rng(0)
    for m, n in ((1, 5), (3, 13), (4, 1), (2, 40)):
        for _ in range(50):
            # Mixed magnitudes, so that the order of the additions shows in the last bits.
            M = rng.normal(size=(m, n)) * 10.0 ** rng.integers(-8, 9, size=(m, n))
            v = rng.normal(size=n) * 10.0 ** rng.integers(-8, 9, size=n)
            assert ordered_matvec(M, v).tobytes() == _c_loop(M, v).tobytes()


def test_signed_zeros_and_an_empty_row_start_from_positive_zero():
    M = np.array([[-0.0, 0.0], [1.0, -1.0]])
    v = np.array([1.0, 1.0])
    out = ordered_matvec(M, v)
    assert np.signbit(out).tolist() == [False, False]  # 0.0 + (-0.0) = +0.0, as in C
    assert ordered_matvec(np.zeros((2, 0)), np.zeros(0)).tolist() == [0.0, 0.0]
