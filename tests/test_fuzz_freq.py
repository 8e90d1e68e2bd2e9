"""Hostile-input matrix over the frequency domain of quadid.ident: model responses and their
bands, Bode data, margins, d2c / c2d, the non-parametric estimates, FrequencyResponse and
(see tests/hostile.py; compare_models and ModelComparison are in test_fuzz_pem.py)."""

import warnings

import control
import numpy as np
from scipy import signal

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import ident

TS = 0.01

# NaN is documented output where the input carried no power at a frequency (the estimate does
# not exist there): noise_spectrum of the non-parametric estimates; the Bode bands of a model
# without covariance or at a zero of |G| are NaN (not known).
NO_POWER = ("noise_spectrum",)
BANDS = ("mag_db_lo", "mag_db_hi", "phase_deg_lo", "phase_deg_hi")
# a model from c2d carries no estimation statistics (NaN: not known), as the constructor's
# defaults; a comparison's AIC is NaN for such a model
UNKNOWN_STATS = ("cov", "noise_variance", "aic", "fpe", "cond")


def _data(n=400, seed=1):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = signal.lfilter([0.0, 0.5, 0.3], [1.0, -1.2, 0.5], u) + 0.05 * rng.standard_normal(n)
    return y, u


def _entries(tmp):
    y, u = _data()
    d = qi.IdData(y, u, TS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = qi.arx(d, 2, 2, 1)
    w = np.array([0.5, 5.0, 50.0, 200.0])
    r = u + 0.0
    fr = m.freqresp(w, mc=20, seed=3)
    frd = fr.to_dict()
    sp = ident.spa(d, gamma=20, w=w)
    g = fr.response.copy()
    sd = fr.sd.copy()
    ctrl = control.tf([1.2, -1.0], [1.0, -1.0], TS)
    return [
        Entry("freqresp", ident.freqresp, (m, w), {"mc": 10, "seed": 1}),
        Entry("PolyModel.freqresp", m.freqresp, (w,)),
        Entry("PolyModel.bode", m.bode, (w,), {"k": 2.0}, nan_ok=BANDS),
        Entry("PolyModel.margins", m.margins, (3.0,), skip={"input": "index checked with the other methods"}),
        Entry("PolyModel.margins controller", m.margins, (ctrl,)),
        Entry("PolyModel.crossover", m.crossover, (0,)),
        Entry("PolyModel.to_control", m.to_control, ()),
        Entry("PolyModel.d2c", m.d2c, ("zoh", 0)),
        Entry("PolyModel.d2c tustin", m.d2c, ("tustin",)),
        Entry("c2d", ident.c2d, ((np.array([0.8009, -3.141]), np.array([1.0, 3.449, 1.414])), 0.03, "zoh"), nan_ok=UNKNOWN_STATS),
        Entry("c2d tf", ident.c2d, (control.tf([0.8009, -3.141], [1.0, 3.449, 1.414]), 0.03, "tustin"), nan_ok=UNKNOWN_STATS),
        Entry("spa", ident.spa, (d,), {"gamma": 20, "window": "hann", "w": w}, nan_ok=NO_POWER),
        Entry("etfe", ident.etfe, (d,), {"smoothing": 4}, nan_ok=NO_POWER),
        Entry("h1", ident.h1, (d,), {"nperseg": 64, "window": "hann", "detrend": "constant"}, nan_ok=NO_POWER),
        Entry("closed_loop_frf", ident.closed_loop_frf, (d, r), {"nperseg": 64}, nan_ok=NO_POWER),
        Entry(
            "FrequencyResponse",
            ident.FrequencyResponse,
            (w, g, TS),
            {"method": "model", "sd": sd, "coherence": np.array([0.9, 0.8, 0.7, 0.1])},
        ),
        Entry("FrequencyResponse.from_dict", ident.FrequencyResponse.from_dict, (frd,)),
        Entry("FrequencyResponse.bode", fr.bode, (3.0,)),
        Entry("FrequencyResponse.to_dict", fr.to_dict, ()),
        Entry("FrequencyResponse spa bode", sp.bode, (1.0,), nan_ok=BANDS),
        Entry("save FrequencyResponse", qi.save, (fr, Path_(f"{tmp}/fr.json"))),
    ]


def test_frequency_domain_survives_the_hostile_matrix(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert_clean(_entries(str(tmp_path)), str(tmp_path), min_cases=600)
