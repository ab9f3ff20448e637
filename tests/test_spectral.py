"""The one Welch routine (damperml.ml.spectral) against scipy's welch and csd."""

import numpy as np
import pytest
from scipy import signal

from damperml.ml.spectral import welch_spectra

FS = 200.0


@pytest.mark.parametrize(("detrend", "window", "nfft", "noverlap"),
                         [("linear", "hann", 400, 100), ("constant", "hamming", 301, 0),
                          ("none", "boxcar", 512, 150)])
def test_auto_and_cross_densities_equal_scipy(detrend, window, nfft, noverlap):
    # 2000 segments: many chunks of the segment loop, whose boundaries must not matter
    rng = np.random.default_rng(7)
    n = 300 + 2000 * (300 - noverlap) - 1
    x = rng.standard_normal((n, 2)).cumsum(axis=0) * 1e-2
    y = signal.lfilter([0.5, 0.2], [1.0, -0.3], x, axis=0) + rng.standard_normal(x.shape)
    s = welch_spectra(x, FS, 300, noverlap, nfft, y=y, window=window, detrend=detrend)
    kw = {"fs": FS, "window": window, "nperseg": 300, "noverlap": noverlap, "nfft": nfft,
          "detrend": False if detrend == "none" else detrend, "axis": 0}
    f, pxx = signal.welch(x, **kw)
    _, pyy = signal.welch(y, **kw)
    _, pxy = signal.csd(x, y, **kw)
    assert s.n_segments == 1 + (n - 300) // (300 - noverlap)
    np.testing.assert_allclose(s.freqs_hz, f, rtol=1e-15)
    np.testing.assert_allclose(s.pxx, pxx, rtol=1e-10)
    np.testing.assert_allclose(s.pyy, pyy, rtol=1e-10)
    np.testing.assert_allclose(s.pxy, pxy, rtol=1e-10, atol=1e-12 * np.abs(pxy).max())
    alone = welch_spectra(x, FS, 300, noverlap, nfft, window=window, detrend=detrend)
    assert alone.pyy is None and alone.pxy is None
    np.testing.assert_allclose(alone.pxx, s.pxx, rtol=1e-13)
    cut = welch_spectra(x, FS, 300, noverlap, nfft, y=y, window=window, detrend=detrend,
                        max_freq_hz=20.0)
    keep = f < 20.0
    assert np.array_equal(cut.freqs_hz, s.freqs_hz[keep])
    np.testing.assert_allclose(cut.pxy, s.pxy[keep], rtol=1e-13)


def test_parseval_the_density_integrates_to_the_windowed_mean_square():
    x = np.random.default_rng(0).standard_normal((1000, 1))
    s = welch_spectra(x, FS, 1000, 0, 1000, window="boxcar", detrend="none")
    np.testing.assert_allclose(s.pxx.sum() * FS / 1000, np.mean(x**2), rtol=1e-12)


def test_bad_arguments_are_named():
    x = np.zeros((100, 1))
    for kwargs, match in (({"nperseg": 101}, "nperseg = 101"), ({"noverlap": 50}, "noverlap"),
                          ({"nfft": 10}, "nfft = 10"), ({"detrend": "cubic"}, "detrend")):
        args = {"nperseg": 50, "noverlap": 25, "nfft": 64, **kwargs}
        detrend = args.pop("detrend", "linear")
        with pytest.raises(ValueError, match=match):
            welch_spectra(x, FS, args["nperseg"], args["noverlap"], args["nfft"], detrend=detrend)
    with pytest.raises(ValueError, match="y has shape"):
        welch_spectra(x, FS, 50, 25, 64, y=np.zeros((100, 2)))
