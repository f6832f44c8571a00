"""inscore.sensors.allan: the simulated ADEV against the datasheet figures and the closed form, at two h."""

import math

import numpy as np
import pytest

import inscore
from inscore.sensors import SENSOR_GRADES
from inscore.sensors.allan import (
    GM_PEAK_RATIO,
    GM_PEAK_TAU,
    adev_closed_form,
    allan_deviation,
    bias_instability_region,
    gm_peak,
    read_white_noise,
    still_error,
    still_errors,
    taus_for,
)

DURATION = 600.0
RUNS = 6          # Allan variances averaged: one recording's ADEV at duration/20 scatters ~14 %


def test_still_errors_are_the_simulation_of_a_still_imu():
    sc = SENSOR_GRADES["consumer"].scenario(profile="still", duration=30.0)
    sim = inscore.simulate(sc, seed=7)
    a, g = still_errors(sc, seed=7)
    assert np.array_equal(a, sim.a_m - sim.a)
    assert np.array_equal(g, sim.omega_m - sim.omega)
    # one sensor alone: the same numbers (each sensor's noise streams are its own)
    assert np.array_equal(still_error(sc, "accel", seed=7), a)
    assert np.array_equal(still_error(sc, "gyro", seed=7), g)


def test_closed_form_limits_and_peak():
    tau = np.geomspace(1e-6, 1e6, 200)
    q, qb, T = 1e-4, 2e-6, 100.0
    ad = adev_closed_form(tau, q, qb, T)
    small, large = tau < 1e-3 * T, tau > 1e4 * T
    # tau << T: white + rate random walk qb tau / 3; tau >> T: white with q + qb T^2
    assert np.allclose(ad[small] ** 2, q / tau[small] + qb * tau[small] / 3, rtol=1e-3)
    assert np.allclose(ad[large] ** 2, (q + qb * T ** 2) / tau[large], rtol=1e-3)
    assert np.all(np.isfinite(ad)) and np.all(ad > 0)
    # the series and the direct formula meet at tau/T = 0.01
    x = np.array([0.0099999, 0.0100001]) * T
    v = adev_closed_form(x, 0.0, qb, T)
    assert v[1] / v[0] == pytest.approx(math.sqrt(x[1] / x[0]), rel=1e-6)
    sigma = math.sqrt(qb * T / 2)
    assert adev_closed_form(GM_PEAK_TAU * T, 0.0, qb, T) == pytest.approx(GM_PEAK_RATIO * sigma)
    assert 1.85 < GM_PEAK_TAU < 1.95 and 0.60 < GM_PEAK_RATIO < 0.63
    assert (GM_PEAK_TAU, GM_PEAK_RATIO) == gm_peak()  # the written-out values are the computed ones


def test_taus_hold_one_second():
    assert np.any(np.isclose(taus_for(0.01, 3600), 1.0))
    assert taus_for(0.01, 3600)[0] == pytest.approx(0.01)
    assert taus_for(0.01, 3600)[-1] <= 360.0


@pytest.fixture(scope="module")
def curves():
    out = {}
    for name, g in SENSOR_GRADES.items():
        for h in (0.01, 0.001):
            out[name, h] = allan_deviation(g.scenario(h=h), duration=DURATION, seed=11, runs=RUNS,
                                            max_samples=61_000)
    return out


@pytest.mark.parametrize("h", [0.01, 0.001])
@pytest.mark.parametrize("name", list(SENSOR_GRADES))
def test_adev_reads_the_datasheet_and_follows_the_closed_form(curves, name, h):
    g, r = SENSOR_GRADES[name], curves[name, h]
    for sensor, nd in (("accel", g.accel_nd_si), ("gyro", g.gyro_nd_si)):
        c = getattr(r, sensor)
        # the -1/2 line read at tau = 1 s is the datasheet's VRW / ARW (SI)
        assert read_white_noise(c.tau, c.adev) == pytest.approx(nd, rel=0.10), sensor
        # ... and so is the curve itself at 1 s wherever white noise dominates there
        one = np.isclose(c.tau, 1.0)
        assert one.sum() == 1
        cf1 = r.closed_form(sensor, 1.0)
        if cf1 < 1.02 * nd:
            assert c.adev[one][0] == pytest.approx(nd, rel=0.10), sensor
        # the whole curve follows the closed form from 10 h to duration / 20
        m = (c.tau >= 10 * h * (1 - 1e-9)) & (c.tau <= DURATION / 20 * (1 + 1e-9))
        assert m.sum() >= 8
        ratio = c.adev[m] / r.closed_form(sensor)[m]
        assert np.all(np.abs(ratio - 1) < 0.15), (sensor, c.tau[m], ratio)


@pytest.mark.parametrize("name", ["lab", "consumer", "tactical", "gis-high"])
def test_h_invariance_same_sensor_same_curve(curves, name):
    a, b = curves[name, 0.01], curves[name, 0.001]
    for sensor in ("accel", "gyro"):
        ca, cb = getattr(a, sensor), getattr(b, sensor)
        common = np.intersect1d(np.round(ca.tau, 9), np.round(cb.tau, 9))
        common = common[(common >= 0.1) & (common <= DURATION / 20)]
        va = np.interp(common, ca.tau, ca.adev)
        vb = np.interp(common, cb.tau, cb.adev)
        assert len(common) >= 6
        assert np.all(np.abs(va / vb - 1) < 0.2), (sensor, common, va / vb)


def test_bias_instability_region_brackets_the_peak():
    g = SENSOR_GRADES["consumer"]
    f = g.fields()
    lo, hi, top = bias_instability_region(f["q3"], f["q4"], f["T2"], tau_max=1e5)
    assert lo < GM_PEAK_TAU * f["T2"] < hi
    assert top == pytest.approx(GM_PEAK_RATIO * g.gyro_bias_si, rel=0.05)
    assert bias_instability_region(f["q3"], 0.0, f["T2"], tau_max=1e5) is None


def test_bad_arguments_are_one_sentence():
    with pytest.raises(inscore.InscoreValueError, match="runs = 0"):
        allan_deviation(runs=0)
    with pytest.raises(inscore.InscoreValueError, match="duration = -1"):
        still_errors(duration=-1)
    with pytest.raises(inscore.InscoreValueError, match="sensor = 'mag'"):
        still_error(sensor="mag")


# --------------------------------------------------------------------------- numpy vs allantools
def _series(kind: str, n: int, rng) -> np.ndarray:
    """A rate series of ``kind``: white, white + random walk, or with an offset and a trend."""
    w = rng.standard_normal(n)
    if kind == "white":
        return 1e-3 * w
    if kind == "random walk":
        return 1e-3 * w + 1e-5 * np.cumsum(rng.standard_normal(n))
    return 3.0 + 1e-4 * w + 1e-7 * np.arange(n)      # offset and drift: the mean is removed


@pytest.mark.parametrize("kind, n, tau0", [("white", 1_000, 1.0), ("random walk", 54_321, 0.01),
                                           ("offset", 200_001, 0.005)])
def test_numpy_oadev_is_allantools_oadev(kind, n, tau0):
    allantools = pytest.importorskip("allantools")
    from inscore.sensors.allan import oadev_of_rates

    y = _series(kind, n, np.random.default_rng(n))
    for m in (np.array([1, 2, 3, 4]), np.unique(np.geomspace(1, n // 3, 17).astype(int))):
        _t, ref, _e, _n = allantools.oadev(y, rate=1 / tau0, data_type="freq", taus=m * tau0)
        got = oadev_of_rates(y, tau0, m)
        assert np.max(np.abs(got / ref - 1)) < 1e-12, (kind, m)


def test_numpy_edf_is_allantools_greenhall_edf():
    allantools = pytest.importorskip("allantools")
    from inscore.sensors.allan import edf_greenhall

    # every branch of Greenhall's case 2: the basic sum with m' = m and m' = inf, the table fit,
    # and the basic sum of J_max terms
    for alpha in (0, -1, -2):
        for n in (100, 1_000, 123_457, 4_000_000):
            for m in (1, 2, 3, 10, 33, 34, 100, 1_000, 30_000):
                if 2 * m + 2 >= n:
                    continue
                ref = allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n, overlapping=True,
                                               modified=False)
                assert edf_greenhall(alpha, m, n) == pytest.approx(ref, rel=1e-12), (alpha, m, n)


def test_the_allan_tools_run_without_allantools():
    """allantools is a test extra: the engine's ADEV, edf and fit never import it."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['allantools'] = None\n"
            "import numpy as np\n"
            "import inscore\n"
            "a, g = inscore.still_errors(duration=200.0)\n"
            "c = inscore.allan_of_series(g, 0.01)\n"
            "assert c.edf.min() > 0 and c.adev.min() > 0\n"
            "rec = {'gyro': inscore.sensors.Series('gyro', 0.01 * np.arange(len(g)), g, 'g')}\n"
            "print(inscore.fit_text(inscore.fit_recording(rec)['gyro']).splitlines()[0])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("gyro: tau")


# --------------------------------------------------------------------------- the IEEE readings
DATA = __import__("pathlib").Path(__file__).parent / "data"


def _flicker(n: int, h: float, B: float, rng) -> np.ndarray:
    """Flicker rate noise of bias instability ``B``: two-sided PSD ``B^2 / (2 pi f)`` (IEEE Std
    952, C.1.3), i.e. one-sided ``B^2 / (pi f)``, shaped in the frequency domain."""
    f = np.fft.rfftfreq(n, h)
    S = np.zeros_like(f)
    S[1:] = B ** 2 / (math.pi * f[1:])
    X = np.sqrt(S * n / (2 * h)) * (rng.standard_normal(len(f)) + 1j * rng.standard_normal(len(f)))
    return np.fft.irfft(X / math.sqrt(2), n)


def test_ieee_readings_recover_white_flicker_and_random_walk():
    """Known parts: white noise N (ADEV N / sqrt(tau)), flicker B (floor 0.664 B), rate random
    walk K (K sqrt(tau / 3)); four 58-hour recordings at 10 Hz, their Allan variances averaged.
    The readings recover N within 5 %, B within 10 % and K within 25 % (the IEEE readings are
    biased up by the neighbouring terms where the lines meet: about 3 %, 6 % and 12 % here)."""
    from inscore.sensors.allan import ieee_readings

    h, n, N, B, K = 0.1, 2 ** 21, 2e-4, 2e-4, 1e-5
    ys = []
    for k in range(4):
        rng = np.random.default_rng([27, k])
        ys.append(N / math.sqrt(h) * rng.standard_normal(n) + _flicker(n, h, B, rng)
                  + K * math.sqrt(h) * np.cumsum(rng.standard_normal(n)))
    r = ieee_readings(inscore.allan_of_series(ys, h, max_samples=10 ** 7, longest=0.2))
    assert r.noise_density == pytest.approx(N, rel=0.05)
    assert r.bias_instability == pytest.approx(B, rel=0.10) and r.bias_is_floor
    assert 5 < r.bias_tau < 500          # between the white and the random-walk lines
    assert r.rate_random_walk == pytest.approx(K, rel=0.25)
    assert r.bent_below is None          # nothing filtered
    # white noise alone: no floor (the curve still falls) and no +1/2 line
    w = ieee_readings(inscore.allan_of_series(N / math.sqrt(h) * np.random.default_rng(1)
                                              .standard_normal(2 ** 18), h, longest=0.2))
    assert w.noise_density == pytest.approx(N, rel=0.02)
    assert not w.bias_is_floor and w.rate_random_walk is None


def test_filtered_short_taus_are_detected_and_left_out():
    """A phone's low-pass filter (here first order, 3 samples) puts the shortest taus under the
    -1/2 line; the reading detects them, reads N past them (within 5 %), the fit leaves them out
    and its text says so."""
    from scipy.signal import lfilter

    from inscore.sensors.allan import ieee_readings

    h, N = 0.01, 1e-3
    y = lfilter([0.3], [1, -0.7], N / math.sqrt(h) * np.random.default_rng(5).standard_normal(2 ** 19))
    r = ieee_readings(inscore.allan_of_series(y, h))
    assert r.bent_kind == "flatter" and 0.05 <= r.bent_below <= 1.0
    assert r.noise_density == pytest.approx(N, rel=0.05)
    t = np.arange(len(y)) * h
    fit = inscore.fit_recording({"gyro": inscore.sensors.Series("gyro", t, y, "filtered")})["gyro"]
    assert fit.tau_min == r.bent_below and fit.q_white.value == pytest.approx(N ** 2, rel=0.1)
    text = inscore.fit_text(fit)
    assert f"below {r.bent_below:.3g} s the curve lies under the -1/2 line" in text
    assert "left out of the noise density and of the fit" in text


def test_ieee_readings_of_a_published_example():
    """allantools' pink-frequency test vector (tests/data/allantools-pink, LGPL-3.0) and the
    overlapping ADEV Stable32 published for it: our curve is Stable32's within 0.1 %, and the
    bias instability read on ours is the one read on Stable32's table within 10 % (a flicker
    floor: no -1/2 line at the short taus, no +1/2 line)."""
    from inscore.sensors.allan import AllanCurve, ieee_readings, oadev_of_rates

    y = np.loadtxt(DATA / "allantools-pink" / "pink_frequency.txt")
    s32 = np.loadtxt(DATA / "allantools-pink" / "s32_oadev_octave.txt")   # AF, tau, #, alpha, min, sigma, max
    m, published = s32[:, 0].astype(int), s32[:, 5]
    ours = oadev_of_rates(y, 1.0, m)
    assert np.max(np.abs(ours / published - 1)) < 1e-3
    edf = np.full(len(m), 100.0)
    r = ieee_readings(AllanCurve(m * 1.0, ours, edf))
    ref = ieee_readings(AllanCurve(m * 1.0, published, edf))
    assert r.bias_is_floor and r.bias_instability == pytest.approx(ref.bias_instability, rel=0.10)
    assert r.bias_instability == pytest.approx(published[:7].mean() / 0.664, rel=0.10)
    assert r.noise_density is None and r.rate_random_walk is None


def test_the_fit_says_what_its_chi2_means():
    from inscore.sensors.fit import chi2_text

    assert "within their own scatter" in chi2_text(11.6, 12)
    bad = chi2_text(971, 12)
    assert "about 9 times their own scatter" in bad and "12 ± 4.9" in bad
    assert "no degrees of freedom" in chi2_text(0.0, 0)


def test_the_fit_says_where_the_model_holds_and_what_lies_beyond():
    """White noise and a flicker floor: the white + Gauss-Markov model follows the curve up to
    some tens of seconds, and the text says the flicker floor beyond is what it cannot follow."""
    h, n, N, B = 0.1, 2 ** 19, 2e-4, 2e-4
    rng = np.random.default_rng(3)
    y = N / math.sqrt(h) * rng.standard_normal(n) + _flicker(n, h, B, rng)
    fit = inscore.fit_recording({"gyro": inscore.sensors.Series("gyro", np.arange(n) * h, y, "g")})["gyro"]
    lo, hi = fit.agreement()
    assert lo == pytest.approx(h) and 10 <= hi <= 300
    model, measured = fit.model(fit.curve.tau), fit.curve.adev
    inside = (fit.curve.tau >= lo) & (fit.curve.tau <= hi)
    assert np.all(np.abs(model[inside] / measured[inside] - 1) <= 0.25)
    assert abs(model[fit.curve.tau > hi][0] / measured[fit.curve.tau > hi][0] - 1) > 0.25
    text = inscore.fit_text(fit)
    assert f"beyond {hi:.3g} s the recording shows a flicker floor the Gauss-Markov model cannot " \
           "follow: a run longer than that underestimates the bias wander." in text
    assert "times their own scatter away from the model" in text      # chi2 >> dof, in words
