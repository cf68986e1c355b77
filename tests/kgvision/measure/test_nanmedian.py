"""``_common.nanmedian_axis0``: numpy's ``nanmedian(axis=0)`` bit for bit (the ghost-free
background of a bounce is built from it, and its measurement must not move)."""
import numpy as np
import pytest

from kgvision.measure._common import nanmedian_axis0


@pytest.mark.parametrize("n", [1, 2, 3, 35, 36])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_same_bits_as_numpy(n, dtype):
    rng = np.random.default_rng(n)
    a = (rng.integers(0, 256, (n, 7, 9)) / rng.uniform(0.8, 1.2, (n, 1, 1))).astype(dtype)
    a[rng.random(a.shape) < 0.4] = np.nan
    a[:, 0, 0] = np.nan                          # a pixel covered in every sample
    a[:, 1, 1] = 3.0                             # ties
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        ref = np.nanmedian(a, axis=0)
    got = nanmedian_axis0(a)
    assert got.dtype == ref.dtype and got.shape == ref.shape
    assert np.isnan(got[0, 0])
    assert np.array_equal(got.view(np.uint8), ref.view(np.uint8))   # NaNs in the same places


def test_without_nans_is_the_median():
    a = np.arange(24, dtype=np.float32).reshape(4, 3, 2)[::-1]
    assert np.array_equal(nanmedian_axis0(a), np.median(a, axis=0))
    assert nanmedian_axis0(a)[0, 0] == np.float32(9.0)          # (6 + 12) / 2
