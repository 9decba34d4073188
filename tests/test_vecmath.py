"""controller.spiking.vecmath: libmvec's vector exp/log/expm1 inside numba kernels, and the scalar fallback."""
import math

import numba
import numpy as np
import pytest

from controller.spiking import vecmath as vm


@numba.njit
def _apply4(f_id, x, scalar=False):
    """Function f_id (0 exp, 1 log, 2 expm1) four lanes at a time, by vecmath's call or its scalar fallback."""
    y = np.empty_like(x)
    for i in range(0, x.size, 4):
        if scalar:
            if f_id == 0:
                vm._exp4_scalar(x, y, i)
            elif f_id == 1:
                vm._log4_scalar(x, y, i)
            else:
                vm._expm1_4_scalar(x, y, i)
        elif f_id == 0:
            vm.exp4(x, y, i)
        elif f_id == 1:
            vm.log4(x, y, i)
        else:
            vm.expm1_4(x, y, i)
    return y


def _ulps(a, b):
    return np.max(np.abs(a - b) / np.spacing(np.maximum(np.abs(b), np.finfo(float).tiny)))


RNG = np.random.default_rng(0)
CASES = {   # sizes are multiples of 4 (the helpers above take whole vectors)
    0: (math.exp, np.concatenate([-RNG.uniform(0, 700, 400), RNG.uniform(-1e-3, 1e-3, 400),
                                  [0.0, -1e-300, 1.0, 2.5]])),
    1: (math.log, np.concatenate([RNG.uniform(1.0, 3.0, 400), 10 ** RNG.uniform(-300, 300, 400),
                                  [1.0, 2.0, 0.5, 1e-3]])),
    2: (math.expm1, np.concatenate([-RNG.uniform(0, 5, 400), RNG.uniform(-1e-8, 1e-8, 400),
                                    [0.0, -1e-3, 1e-3, -30.0]])),
}


@pytest.mark.parametrize("f_id", [0, 1, 2])
def test_vector_calls_match_libm_within_4_ulp(f_id):
    ref_fn, x = CASES[f_id]
    ref = np.array([ref_fn(v) for v in x])
    assert _ulps(_apply4(f_id, x), ref) <= 4
    assert _ulps(_apply4(f_id, x, True), ref) == 0   # the fallback is libm itself


def test_vexp_covers_every_element_and_the_special_values():
    for n in (0, 1, 7, 8, 9, 1003):   # tails shorter than a vector
        x = -RNG.uniform(0, 50, n)
        y = np.full(n, np.nan)
        vm.vexp(x, y)
        assert _ulps(y, np.exp(x)) <= 4 if n else y.size == 0
    x = np.array([0.0, -np.inf, -800.0, np.nan, -1e-12, 0.0, 0.0, 0.0, -745.2])
    y = np.empty_like(x)
    vm.vexp(x, y)
    np.testing.assert_array_equal(y[:3], [1.0, 0.0, 0.0])
    assert np.isnan(y[3]) and y[4] == pytest.approx(1.0 - 1e-12, rel=1e-15)


def test_libmvec_is_found_on_glibc_x86_64_with_avx2():
    import platform

    import llvmlite.binding as llvm

    feats = llvm.get_host_cpu_features()
    glibc = platform.libc_ver()[0] == "glibc"
    if glibc and platform.machine() == "x86_64" and feats.get("avx2") and feats.get("fma"):
        assert vm.HAVE_LIBMVEC, "glibc x86-64 with AVX2: libmvec should have been loaded"
    assert vm.HAVE_AVX512 <= vm.HAVE_LIBMVEC and vm.HAVE_EXPM1 <= vm.HAVE_LIBMVEC
