"""Frequency domain of polynomial models: response against python-control, the analytic
Jacobian against differences, first-order bands against Monte Carlo (parameter draws and
repeated identification), d2c / c2d round trips against scipy's discretisation, margins
against python-control."""

import math
import warnings

import control
import numpy as np
import pytest
from scipy import signal

import quadid as qi
from quadid import ident

TS = 0.03


def _model(a, b, nb, nk, ts=TS, cov=None):
    return qi.PolyModel(a, b, ts, na=len(a) - 1, nb=nb, nk=nk, cov=cov)


def _with_f(model, f, nf, cov=None):
    """The same model with F polynomials ``B/(A F)`` (params in the order a, b, f)."""
    nb, nk = list(np.atleast_1d(model.nb)), list(np.atleast_1d(model.nk))
    return qi.PolyModel(model.a, model.b, model.ts, na=model.na, nb=nb, nk=nk, f=f, nf=nf, cov=cov)


def test_response_matches_python_control():
    m = _model([1.0, -1.2, 0.5], [0.0, 0.3, 0.1], [2], [1])
    w = np.logspace(-1, math.log10(0.999 * math.pi / TS), 40)
    fr = m.freqresp(w)
    ref = control.frequency_response(control.tf([0.0, 0.3, 0.1], [1.0, -1.2, 0.5], TS), w)
    g = np.asarray(ref.complex).reshape(-1)
    np.testing.assert_allclose(fr.response, g, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fr.mag_db, 20 * np.log10(np.abs(g)), rtol=1e-12)


def test_miso_response_per_input_matches_python_control():
    b = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, -0.2]])
    m = _model([1.0, -0.7], b, [1, 1], [1, 2])
    w = np.linspace(0.5, 100.0, 30)
    fr = m.freqresp(w)
    assert fr.response.shape == (2, 30)
    for i in range(2):
        ref = control.frequency_response(control.tf(list(b[i]), [1.0, -0.7, 0.0], TS), w)
        np.testing.assert_allclose(fr.response[i], np.asarray(ref.complex).reshape(-1), rtol=1e-12)


def test_f_polynomial_enters_the_response():
    m = _with_f(_model([1.0], [0.0, 0.4, 0.2], [2], [1]), [1.0, -0.6, 0.1], [2])
    w = np.linspace(0.1, 100.0, 25)
    ref = control.frequency_response(control.tf([0.0, 0.4, 0.2], [1.0, -0.6, 0.1], TS), w)
    np.testing.assert_allclose(m.freqresp(w).response, np.asarray(ref.complex).reshape(-1), rtol=1e-12)
    np.testing.assert_allclose(
        np.asarray(control.frequency_response(m.to_control(), w).complex).reshape(-1),
        np.asarray(ref.complex).reshape(-1),
        rtol=1e-12,
    )


def _numeric_sd(model_of, theta, cov, w):
    """First-order band by central differences of the response (independent of the core's
    analytic Jacobian)."""
    h = 1e-7
    g0 = model_of(theta).freqresp(w).response
    jr, ji = [], []
    for k in range(theta.size):
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        dg = (model_of(tp).freqresp(w).response - model_of(tm).freqresp(w).response) / (2 * h)
        jr.append(dg.real)
        ji.append(dg.imag)
    jr, ji = np.array(jr), np.array(ji)
    vr = np.einsum("iw,ij,jw->w", jr, cov, jr)
    vi = np.einsum("iw,ij,jw->w", ji, cov, ji)
    cri = np.einsum("iw,ij,jw->w", jr, cov, ji)
    m2 = np.abs(g0) ** 2
    sm = np.sqrt((g0.real**2 * vr + 2 * g0.real * g0.imag * cri + g0.imag**2 * vi) / m2)
    sp = np.sqrt((g0.imag**2 * vr - 2 * g0.real * g0.imag * cri + g0.real**2 * vi) / m2**2)
    return sm, sp


def test_first_order_band_matches_differences_with_f():
    theta = np.array([-0.5, 0.4, 0.2, -0.6, 0.1])  # a1, b1, b2, f1, f2
    rng = np.random.default_rng(3)
    q = rng.standard_normal((5, 5))
    cov = 1e-4 * (q @ q.T + np.eye(5))

    def model_of(t):
        m = _with_f(qi.PolyModel([1.0, t[0]], [0.0, t[1], t[2]], TS, na=1, nb=[2], nk=[1]), [1.0, t[3], t[4]], [2], cov)
        np.testing.assert_array_equal(m.params, t)  # params in the order a, b, f
        return m

    w = np.linspace(0.3, 90.0, 15)
    fr = model_of(theta).freqresp(w)
    sm, sp = _numeric_sd(model_of, theta, cov, w)
    np.testing.assert_allclose(fr.sd_mag, sm, rtol=1e-5)
    np.testing.assert_allclose(fr.sd_phase, sp, rtol=1e-5)


def test_monte_carlo_option_agrees_with_first_order_and_is_seeded():
    cov = np.diag([1e-6, 4e-6, 1e-6])
    m = _model([1.0, -0.8], [0.0, 0.5, 0.2], [2], [1], cov=cov)
    w = np.linspace(0.5, 80.0, 10)
    fr = m.freqresp(w, mc=4000, seed=7)
    again = m.freqresp(w, mc=4000, seed=7)
    np.testing.assert_array_equal(fr.mc_sd_mag, again.mc_sd_mag)
    assert fr.info["mc_seed"] == 7 and fr.info["mc_draws"] == 4000
    np.testing.assert_allclose(fr.mc_sd_mag, fr.sd_mag, rtol=0.08)
    np.testing.assert_allclose(fr.mc_sd_phase, fr.sd_phase, rtol=0.08)


def test_reported_band_matches_the_spread_of_repeated_identification():
    """ARX fits on 200 seeded noise realisations: the spread of |G| and arg G across the fits
    agrees with the mean reported first-order band within 20 %."""
    a, b = [1.0, -0.7], [0.0, 0.5, 0.25]
    n = 600
    rng = np.random.default_rng(42)
    u = np.sign(rng.standard_normal(n))
    w = np.array([0.5, 5.0, 30.0, 80.0])
    mags, phs, sds, sdp = [], [], [], []
    for _ in range(200):
        e = 0.1 * rng.standard_normal(n)
        y = signal.lfilter(b, a, u) + signal.lfilter([1.0], a, e)
        m = qi.arx(qi.IdData(y, u, TS), 1, 2, 1)
        fr = m.freqresp(w)
        mags.append(np.abs(fr.response))
        phs.append(np.angle(fr.response))
        sds.append(fr.sd_mag)
        sdp.append(fr.sd_phase)
    np.testing.assert_allclose(np.std(mags, axis=0, ddof=1), np.mean(sds, axis=0), rtol=0.2)
    np.testing.assert_allclose(np.std(phs, axis=0, ddof=1), np.mean(sdp, axis=0), rtol=0.2)


def test_bode_bands_are_k_sd_in_db():
    cov = np.diag([1e-4, 1e-4, 1e-4])
    m = _model([1.0, -0.8], [0.0, 0.5, 0.2], [2], [1], cov=cov)
    bd = m.bode(np.array([1.0, 10.0]), k=2.0)
    fr = m.freqresp(np.array([1.0, 10.0]))
    sdb = 20 / math.log(10) * fr.sd_mag / np.abs(fr.response)
    np.testing.assert_allclose(bd["mag_db_hi"] - bd["mag_db"], 2 * sdb, rtol=1e-12)
    np.testing.assert_allclose(bd["phase_deg"] - bd["phase_deg_lo"], 2 * np.degrees(fr.sd_phase), rtol=1e-12)


def test_model_without_covariance_has_nan_bands():
    m = _model([1.0, -0.8], [0.0, 0.5], [1], [1])
    fr = m.freqresp(np.array([1.0]))
    assert np.isnan(fr.sd_mag).all() and fr.info["cov_known"] is False
    with pytest.raises(qi.InvalidParameterError, match="covariance"):
        m.freqresp(np.array([1.0]), mc=10)


def test_grid_beyond_nyquist_and_pole_on_circle_are_refused():
    m = _model([1.0, -0.8], [0.0, 0.5], [1], [1])
    with pytest.raises(qi.InvalidParameterError, match="pi/ts"):
        m.freqresp(np.array([200.0]))
    integ = _model([1.0, -1.0], [0.0, 1.0], [1], [1])
    with pytest.raises(qi.InvalidParameterError, match="unit circle"):
        integ.freqresp(np.array([0.0]))


YAW_NUM = [0.8009, -3.141]
YAW_DEN = [1.0, 3.449, 1.414]


@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
def test_d2c_inverts_scipy_discretisation_of_the_thesis_yaw_model(method, scipy_method):
    nd, dd, _ = signal.cont2discrete((YAW_NUM, YAW_DEN), TS, method=scipy_method)
    nd = np.atleast_2d(nd)[0]
    # the discrete model in q^-1 form, built directly from scipy's coefficients
    lead = 1 if method == "zoh" else 0
    b = np.concatenate([[0.0] * lead, nd[lead:] / dd[0]])
    m = qi.PolyModel(dd / dd[0], b, TS, na=2, nb=[3 - lead], nk=[lead])
    tf = m.d2c(method)
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.asarray(tf.den[0][0], float)
    np.testing.assert_allclose(den, YAW_DEN, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(num, YAW_NUM, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_c2d_matches_scipy_and_round_trips(method):
    sys = control.tf(YAW_NUM, YAW_DEN)
    m = ident.c2d(sys, TS, method)
    nd, dd, _ = signal.cont2discrete((YAW_NUM, YAW_DEN), TS, method="bilinear" if method == "tustin" else "zoh")
    np.testing.assert_allclose(m.a, dd / dd[0], rtol=1e-12)
    ref = control.frequency_response(control.tf(np.atleast_2d(nd)[0], dd, TS), np.array([0.5, 2.0]))
    np.testing.assert_allclose(m.freqresp(np.array([0.5, 2.0])).response, np.asarray(ref.complex).reshape(-1), rtol=1e-10)
    back = m.d2c(method)
    np.testing.assert_allclose(np.asarray(back.den[0][0]), YAW_DEN, rtol=1e-8)
    np.testing.assert_allclose(np.trim_zeros(np.asarray(back.num[0][0]), "f"), YAW_NUM, rtol=1e-8)
    assert m.nk == (1 if method == "zoh" else 0)


# THESIS §3: the flight controller samples at 250 Hz
TS_THESIS = 1.0 / 250.0


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_thesis_yaw_model_round_trips_at_the_flown_sample_time(method):
    """The thesis printed its yaw-rate model in continuous time; c2d at the flown 250 Hz and
    d2c back give it again to 1e-8 (poles at z = exp(-0.47 ts), exp(-2.98 ts), near 1)."""
    m = ident.c2d((YAW_NUM, YAW_DEN), TS_THESIS, method)
    nd, dd, _ = signal.cont2discrete((YAW_NUM, YAW_DEN), TS_THESIS, method="bilinear" if method == "tustin" else "zoh")
    np.testing.assert_allclose(m.a, dd / dd[0], rtol=1e-13, atol=1e-15)
    back = m.d2c(method)
    np.testing.assert_allclose(np.asarray(back.den[0][0], float), YAW_DEN, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(np.trim_zeros(np.asarray(back.num[0][0], float), "f"), YAW_NUM, rtol=1e-8, atol=1e-8)


def _continuous_crossover(num, den):
    """|N(jw)| = |D(jw)| as a polynomial in x = w^2, |P(jw)|^2 = sum_k x^k (sum_{i+j=2k} ...),
    solved by numpy: the positive real root's square root (rad/s)."""

    def sq(c):
        # |P(jw)|^2 = P(jw) P(-jw), a polynomial in s^2 = -x
        p = np.polymul(c, [v * (-1) ** (len(c) - 1 - i) for i, v in enumerate(c)])
        ev = p[::-1][0::2]  # coefficients of s^0, s^2, s^4, ...
        return np.array([v * (-1) ** k for k, v in enumerate(ev)])[::-1]  # in x = w^2, descending

    r = np.roots(np.polysub(sq(num), sq(den)))
    pos = [v.real for v in r if abs(v.imag) < 1e-12 and v.real > 0]
    assert len(pos) == 1
    return math.sqrt(pos[0])


@pytest.mark.parametrize(
    "num,den,published",
    [(YAW_NUM, YAW_DEN, 0.91), ([7.685, -189.6], [1.0, 19.91, 75.0], 10.2)],
    ids=["yaw", "roll-pitch"],
)
def test_crossover_of_the_thesis_models_at_250_hz(num, den, published):
    """THESIS §7: crossover about 10.2 rad/s (roll, pitch) and 0.91 rad/s (yaw). The discrete
    model at 250 Hz crosses 0 dB where the continuous one does (the hold changes |G| by
    O((w ts)^2)), and near the published figures."""
    m = ident.c2d((num, den), TS_THESIS, "zoh")
    wc = m.crossover()
    exact = _continuous_crossover(num, den)
    # the hold scales |G| by sinc(w ts / 2) = 1 - (w ts)^2 / 24 + ...: within (w_c ts)^2
    assert wc == pytest.approx(exact, rel=(exact * TS_THESIS) ** 2)
    assert wc == pytest.approx(published, rel=0.02)
    # the same crossing from python-control on the continuous model
    _, _, _, _, wgc, _ = control.stability_margins(control.tf(num, den))
    assert wgc == pytest.approx(exact, rel=1e-6)


def test_zoh_d2c_refuses_extra_delay():
    m = _model([1.0, -0.5], [0.0, 0.0, 1.0], [1], [2])
    with pytest.raises(qi.InvalidParameterError, match="delay"):
        m.d2c("zoh")
    # tustin maps the delay exactly: its response at low frequency agrees with the discrete one
    tf = m.d2c("tustin")
    wv = 0.3
    gd = m.freqresp(np.array([wv])).response[0]
    z = np.exp(1j * wv * TS)
    gc_tustin = control.evalfr(tf, 2 / TS * (z - 1) / (z + 1))
    assert abs(gc_tustin - gd) < 1e-10


def test_margins_match_python_control():
    m = _model([1.0, -1.5, 0.56], [0.0, 0.02, 0.015], [2], [1])
    for k in (1.0, 3.0, 8.0):
        mg = m.margins(k)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(k * m.to_control())
        if math.isnan(wgc):
            assert mg["w_gain_crossover"] is None and mg["phase_margin_deg"] is None
        else:
            assert mg["w_gain_crossover"] == pytest.approx(wgc, rel=1e-6)
            assert mg["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
        if math.isfinite(gm):
            assert mg["gain_margin"] == pytest.approx(gm, rel=1e-6)
            assert mg["w_phase_crossover"] == pytest.approx(wpc, rel=1e-6)


def test_margins_with_a_discrete_controller_and_crossover():
    m = _model([1.0, -0.9], [0.0, 0.05], [1], [1])
    pi_ctrl = control.tf([1.2, -1.0], [1.0, -1.0], TS)
    mg = m.margins(pi_ctrl)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(pi_ctrl * m.to_control())
    assert mg["w_gain_crossover"] == pytest.approx(wgc, rel=1e-6)
    assert mg["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    g = m.freqresp(np.array([m.crossover()])).response[0] if m.crossover() else None
    big = _model([1.0, -0.9], [0.0, 0.5], [1], [1])
    wc = big.crossover()
    assert abs(abs(big.freqresp(np.array([wc])).response[0]) - 1.0) < 1e-9
    assert g is None or abs(abs(g) - 1.0) < 1e-9
    with pytest.raises(qi.InvalidParameterError, match="discrete"):
        m.margins(control.tf([1.0], [1.0, 1.0]))


def test_frequency_response_saves_and_loads(tmp_path):
    cov = np.diag([1e-4, 1e-4])
    m = _model([1.0, -0.8], [0.0, 0.5], [1], [1], cov=cov)
    fr = m.freqresp(np.array([0.5, 5.0, 50.0]), mc=50, seed=1)
    p = qi.save(fr, tmp_path / "fr.json")
    back = qi.load(p)
    assert isinstance(back, ident.FrequencyResponse)
    np.testing.assert_array_equal(back.response, fr.response)
    np.testing.assert_array_equal(back.sd_phase, fr.sd_phase)
    np.testing.assert_array_equal(back.mc_sd_mag, fr.mc_sd_mag)


def test_identified_arx_model_warns_nothing_in_freqresp():
    rng = np.random.default_rng(0)
    u = np.sign(rng.standard_normal(400))
    y = signal.lfilter([0.0, 0.5], [1.0, -0.8], u) + 0.01 * rng.standard_normal(400)
    m = qi.arx(qi.IdData(y, u, TS), 1, 1, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fr = m.freqresp()
    assert fr.w.size == 200 and fr.w.max() == pytest.approx(math.pi / TS)
