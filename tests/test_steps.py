"""qi.logs.step_response: a numpy reference of the same algorithm (same numbers to 1e-9), the
true step response of a known closed loop recovered from a flight written as ULog, the
activity rule, determinism, JSON round trip and the ``quadid steps`` command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

import quadid as qi
from quadid import cli, logs

RATE = 250.0
TS = 1.0 / RATE

# Known closed loop setpoint -> rate: y(t) = 1.55 y(t-1) - 0.68 y(t-2) + b r(t-3), unit DC gain
# (poles 0.775 +- 0.28j: an underdamped second-order loop with three samples of delay).
A = np.array([1.0, -1.55, 0.68])
B = np.array([0.0, 0.0, 0.0, 1.0 - 1.55 + 0.68])


def true_step(n: int) -> np.ndarray:
    return lfilter(B, A, np.ones(n))


def stick(n: int, seed: int, amp: float = 2.0) -> np.ndarray:
    """Stick-like rate setpoint [rad/s]: held levels of random height and length, back to 0 now and then."""
    rng = np.random.default_rng(seed)
    r = np.zeros(n)
    k = 0
    while k < n:
        m = int(rng.integers(15, 120))
        r[k : k + m] = 0.0 if rng.random() < 0.25 else rng.uniform(-amp, amp)
        k += m
    return r


def flight_ulog(path, n=15000, seed=1, noise=0.0, gap=None):
    """A PX4 log of the known loop on the roll axis: setpoint, rate (FRD: roll is x), torque."""
    rng = np.random.default_rng(seed + 100)
    r = stick(n, seed)
    y = lfilter(B, A, r) + noise * rng.standard_normal(n)
    t = 2_000_000 + 4000 * np.arange(n, dtype=np.uint64)
    if gap is not None:
        t[gap:] += np.uint64(3_000_000)  # 3 s without records: two experiments
    z = np.zeros(n)
    topics = {
        "vehicle_rates_setpoint": {"roll": r, "pitch": z, "yaw": z},
        "vehicle_angular_velocity": {"xyz": np.column_stack([y, z, z])},
        "vehicle_torque_setpoint": {"xyz": np.column_stack([0.1 * r, z, z])},
    }
    qi.logs.write_ulog(path, topics, {k: t for k in topics})
    return r, y


# -- numpy reference of the algorithm ------------------------------------------------------


def tukey(n: int, alpha: float) -> np.ndarray:
    if alpha <= 0:
        return np.ones(n)
    x = np.arange(n) / (n - 1)
    w = np.ones(n)
    lo, hi = x < alpha / 2, x > 1 - alpha / 2
    w[lo] = 0.5 * (1 - np.cos(2 * np.pi * x[lo] / alpha))
    w[hi] = 0.5 * (1 - np.cos(2 * np.pi * (1 - x[hi]) / alpha))
    return w


def reference(sps, ys, ts, nw, overlap, taper, nr, reg, min_act, band):
    hop = max(1, nw - int(math.floor(overlap * nw + 0.5)))
    m = 1 << int(math.ceil(math.log2(2 * nw)))
    w = tukey(nw, taper)
    resp, wts = [], []
    for r, y in zip(sps, ys):
        for s in range(0, len(r) - nw + 1, hop):
            x, z = r[s : s + nw], y[s : s + nw]
            a = float(np.std(x))
            if not (a > 0 and a >= min_act):
                continue
            sr, sy = np.max(np.abs(x)), np.max(np.abs(z)) or 1.0
            X = np.fft.rfft(x / sr * w, m)
            Z = np.fft.rfft(z / sy * w, m)
            lam = reg * np.mean(np.abs(X) ** 2)
            h = np.fft.irfft(Z * np.conj(X) / (np.abs(X) ** 2 + lam), m)[:nr] * (sy / sr)
            resp.append(np.cumsum(h))
            wts.append(a)
    resp, wts = np.array(resp), np.array(wts)
    rel = wts / wts.max()
    mean = rel @ resp / rel.sum()
    spread = np.sqrt(rel @ (resp - mean) ** 2 / rel.sum())
    return resp, wts, mean, spread, ref_metrics(mean, ts, band)


def ref_metrics(mv, ts, band):
    n = mv.size
    yss = mv[n - math.ceil(n / 5) :].mean()

    def cross(level):
        k = int(np.argmax(mv >= level))
        if k == 0:
            return 0.0
        return ((k - 1) + (level - mv[k - 1]) / (mv[k] - mv[k - 1])) * ts

    out = np.flatnonzero(np.abs(mv - yss) > band * yss)
    return {
        "final_value": yss,
        "rise_time": cross(0.9 * yss) - cross(0.1 * yss),
        "overshoot": max(0.0, 100 * (mv.max() - yss) / yss),
        "settling_time": 0.0 if out.size == 0 else (out[-1] + 1) * ts,
        "peak_time": int(np.argmax(mv)) * ts,
    }


def test_matches_numpy_reference_to_1e_9(tmp_path):
    rng = np.random.default_rng(7)
    r1, r2 = stick(4000, 3), stick(2600, 4)
    y1 = lfilter(B, A, r1) + 0.01 * rng.standard_normal(r1.size)
    y2 = lfilter(B, A, r2) + 0.01 * rng.standard_normal(r2.size)
    d = qi.IdData.merge(qi.IdData(y1, np.column_stack([0 * r1, r1]), TS), qi.IdData(y2, np.column_stack([0 * r2, r2]), TS))
    for overlap, taper, reg in ((0.5, 1.0, 1e-3), (0.75, 0.3, 1e-2), (0.0, 0.0, 1e-4)):
        res = logs.step_response(d, window=1.2, overlap=overlap, taper=taper, response=0.4, reg=reg, min_activity=0.1)
        nw, nr = int(round(1.2 * RATE)), int(round(0.4 * RATE))
        resp, wts, mean, spread, met = reference([r1, r2], [y1, y2], TS, nw, overlap, taper, nr, reg, 0.1, 0.02)
        assert res.responses.shape == resp.shape and res.n_windows == resp.shape[0]
        np.testing.assert_allclose(res.responses, resp, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.weights, wts, rtol=1e-12)
        np.testing.assert_allclose(res.response, mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.spread, spread, rtol=0, atol=1e-9)
        for k, v in met.items():
            assert getattr(res, k) == pytest.approx(v, abs=1e-9), k
        # No window crosses the boundary between the two experiments.
        hop = res.options["hop_samples"]
        n_expected = (4000 - nw) // hop + 1 + (2600 - nw) // hop + 1
        assert res.n_windows_total == n_expected


def test_recovers_the_true_closed_loop_from_a_ulog(tmp_path):
    path = tmp_path / "flight.ulg"
    flight_ulog(path, noise=0.0)
    res = logs.step_response(logs.open(path), "roll", reg=1e-4)
    truth = true_step(res.response.size)
    # Noise-free: the only errors are the taper and the regulariser.
    assert np.max(np.abs(res.response - truth)) < 0.01
    tm = ref_metrics(truth, TS, 0.02)
    assert res.rise_time == pytest.approx(tm["rise_time"], abs=0.5 * TS)
    assert res.overshoot == pytest.approx(tm["overshoot"], abs=1.0)
    assert res.settling_time == pytest.approx(tm["settling_time"], abs=3 * TS)
    assert res.final_value == pytest.approx(1.0, abs=0.01)
    assert res.sources["setpoint"] == "vehicle_rates_setpoint.roll"


def test_recovers_the_closed_loop_with_gyro_noise_and_a_gap(tmp_path):
    path = tmp_path / "noisy.ulg"
    flight_ulog(path, n=30000, noise=0.05, gap=12000)
    res = logs.step_response(logs.open(path), "roll")
    truth = true_step(res.response.size)
    # Gyro noise of 0.05 rad/s against setpoints of +-2 rad/s: within 0.03 of the unit step.
    assert np.max(np.abs(res.response - truth)) < 0.03
    assert {w["experiment"] for w in res.windows} == {0, 1}
    # The spread shrinks where the response settles, it is not the noise floor everywhere.
    assert np.all(res.spread >= 0) and np.max(res.spread) < 0.5


def test_activity_rule_and_weights(tmp_path):
    n = 5000
    r = stick(n, 9)
    r[2000:3500] = 0.3  # sticks still: no activity
    y = lfilter(B, A, r)
    d = qi.IdData(y, np.column_stack([0 * r, r]), TS)
    res = logs.step_response(d, min_activity=0.05)
    for w in res.windows:
        seg = r[w["start"] : w["start"] + res.options["window_samples"]]
        sd = float(np.std(seg))
        assert w["activity"] == pytest.approx(sd, rel=1e-12, abs=1e-15)
        assert w["used"] == (sd > 0 and sd >= 0.05)
    assert 0 < res.n_windows < res.n_windows_total
    np.testing.assert_allclose(res.weights, [w["activity"] for w in res.windows if w["used"]])
    with pytest.raises(qi.errors.TooShortError, match="min_activity"):
        logs.step_response(d, min_activity=100.0)
    flat = qi.IdData(y, np.column_stack([0 * r, np.full(n, 0.5)]), TS)
    with pytest.raises(qi.errors.TooShortError):
        logs.step_response(flat)


def test_deterministic_and_json_round_trip(tmp_path):
    path = tmp_path / "flight.ulg"
    flight_ulog(path, n=6000, noise=0.02)
    log = logs.open(path)
    a = logs.step_response(log, "roll")
    b = logs.step_response(log, "roll")
    assert np.array_equal(a.response, b.response) and np.array_equal(a.responses, b.responses)
    out = qi.save(a, tmp_path / "steps.json")
    c = qi.load(out)
    assert isinstance(c, logs.StepResponse)
    assert np.array_equal(c.response, a.response) and c.rise_time == a.rise_time and c.n_windows == a.n_windows
    assert c.to_dict() == json.loads(json.dumps(a.to_dict()))
    s = a.summary()
    assert "rise time" in s and f"{a.n_windows} of {a.n_windows_total}" in s


def test_bad_options_are_refused(tmp_path):
    r = stick(3000, 2)
    d = qi.IdData(lfilter(B, A, r), np.column_stack([0 * r, r]), TS)
    for kw, err in (
        ({"overlap": 1.0}, qi.errors.InvalidParameterError),
        ({"taper": -0.1}, qi.errors.InvalidParameterError),
        ({"reg": 0.0}, qi.errors.InvalidParameterError),
        ({"window": 0.01}, qi.errors.InvalidParameterError),
        ({"response": 3.0}, qi.errors.InvalidParameterError),
        ({"window": 1e5}, qi.errors.ResourceLimitError),
        ({"min_activity": float("nan")}, qi.errors.InvalidParameterError),
        ({"settle_band": 1.0}, qi.errors.InvalidParameterError),
    ):
        with pytest.raises(err):
            logs.step_response(d, **kw)
    with pytest.raises(qi.errors.TooShortError):
        logs.step_response(qi.IdData(r[:100], np.column_stack([r[:100], r[:100]]), TS))
    with pytest.raises(qi.errors.InvalidParameterError):
        logs.step_response(np.zeros(10))


def test_cli_steps(tmp_path, capsys):
    path = tmp_path / "flight.ulg"
    flight_ulog(path, n=6000)
    assert cli.main(["steps", str(path), "--axis", "roll", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    res = logs.step_response(logs.open(path), "roll")
    assert out["rise_time"] == pytest.approx(res.rise_time, rel=1e-12)
    assert out["overshoot"] == pytest.approx(res.overshoot, rel=1e-12)
    assert out["n_windows"] == res.n_windows
    assert np.allclose(out["response"], res.response)
    assert cli.main(["steps", str(path)]) == 0
    text = capsys.readouterr().out
    assert "rise time" in text and "overshoot" in text and "settling" in text and "windows" in text
    bad = tmp_path / "not_a_log.ulg"
    bad.write_bytes(b"hello, this is not a log" * 10)
    assert cli.main(["steps", str(bad)]) == 2
    assert "LogFormatError" in capsys.readouterr().err
    # A log without a rate setpoint: exit 2 naming what is missing.
    nosp = tmp_path / "nosp.ulg"
    t = 4000 * np.arange(500, dtype=np.uint64)
    qi.logs.write_ulog(nosp, {"vehicle_angular_velocity": {"xyz": np.zeros((500, 3))}}, t)
    assert cli.main(["steps", str(nosp), "--axis", "pitch"]) == 2
    assert "vehicle_rates_setpoint" in capsys.readouterr().err
    assert cli.main(["steps", str(path), "--axis", "sideways"]) == 2
