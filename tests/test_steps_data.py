"""qi.logs.step_response on the shared PX4 logs: the same numbers as the numpy reference of the
algorithm (tests/test_steps.py) on the rate-loop data of each log, read independently through
pyulog, and the step metrics printed for each axis.

What ordinary flights show here: sample_px4_events.ulg is a simulated takeoff, return and
landing whose rate setpoints move by about 0.01-0.03 rad/s; sample_log_small.ulg is a 6.5 s hop
of a VTOL. Neither flies steps or sweeps, so the windows carry little setpoint activity and the
printed metrics (final values far from 1, overshoots of hundreds of percent on some axes) say
that these flights do not determine the closed loop; they are reported, not claimed. The checks
are that the estimate is the algorithm's on the log's own data and that windows without
setpoint activity are left out.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import quadid as qi
from test_steps import reference

pyulog = pytest.importorskip("pyulog")

pytestmark = pytest.mark.data

_SIGN = {"roll": 1.0, "pitch": -1.0, "yaw": -1.0}  # FRD -> FLU
_AXIS = {"roll": 0, "pitch": 1, "yaw": 2}
# Setpoint sd floor of a usable window [rad/s]: below the 0.05 default, these flights barely move
# their sticks (about 0.6 deg/s).
MIN_ACTIVITY = 0.01


def _grid(ref, topic, field, ts_us, s, n, hold):
    """Resampling of a pyulog column on the rate-loop grid, written independently of qi.logs:
    zero-order hold for the controller's output and the setpoint, linear for the gyro."""
    d = ref.get_dataset(topic)
    t = d.data["timestamp"].astype(np.float64)
    v = d.data[field].astype(np.float64)
    g = s + ts_us * np.arange(n)
    if hold:
        return v[np.clip(np.searchsorted(t, g, side="right") - 1, 0, v.size - 1)]
    return np.interp(g, t, v)


def _max_activity(ref, axis, data, window):
    """Largest setpoint sd over the windows of every experiment, from pyulog's columns."""
    nw = int(round(window / data.ts))
    hop = max(1, nw - int(np.floor(0.5 * nw + 0.5)))
    best = 0.0
    for k in range(data.n_experiments):
        n = data.experiment(k).y.size
        r = _grid(ref, "vehicle_rates_setpoint", axis, data.ts * 1e6, float(data.start_timestamps[k]), n, hold=True)
        for s in range(0, n - nw + 1, hop):
            best = max(best, float(np.std(r[s : s + nw])))
    return best


@pytest.mark.parametrize("name", ["sample_px4_events.ulg", "sample_log_small.ulg"])
def test_step_response_of_shared_px4_logs_equals_the_reference(shared_data, name):
    path = os.path.join(str(shared_data), "px4-ulog-pyulog-samples", name)
    ref = pyulog.ULog(path)
    log = qi.logs.open(path)
    print(f"\n{name}:")
    for axis in ("roll", "pitch", "yaw"):
        data = qi.logs.rate_loop(log, axis=axis, setpoint=True)
        ts = data.ts
        window = min(2.0, 0.5 * min(e.y.size for e in data.experiments()) * ts)
        try:
            res = qi.logs.step_response(log, axis, window=window, response=0.5 * window, min_activity=MIN_ACTIVITY)
        except qi.errors.TooShortError:
            # Refused only when no window has the activity: checked on pyulog's columns below.
            res = None
        if res is None:
            act = _max_activity(ref, axis, data, window)
            print(f"  {axis}: no window with setpoint sd >= {MIN_ACTIVITY} rad/s (largest {act:.4f})")
            assert act < MIN_ACTIVITY
            continue
        assert res.sources["setpoint"] == f"vehicle_rates_setpoint.{axis}"
        # The rate loop's signals rebuilt from pyulog's columns on the same grid.
        sign, i = _SIGN[axis], _AXIS[axis]
        sps, ys = [], []
        for k in range(data.n_experiments):
            n = data.experiment(k).y.size
            s = float(data.start_timestamps[k])
            sps.append(sign * _grid(ref, "vehicle_rates_setpoint", axis, ts * 1e6, s, n, hold=True))
            ys.append(sign * _grid(ref, "vehicle_angular_velocity", "xyz[%d]" % i, ts * 1e6, s, n, hold=False))
            np.testing.assert_allclose(data.experiment(k).u[:, -1], sps[-1], rtol=0, atol=1e-12)
        o = res.options
        resp, wts, mean, spread, m = reference(
            sps, ys, ts, o["window_samples"], o["overlap"], o["taper"], res.response.size, o["reg"], o["min_activity"], 0.02
        )
        assert res.n_windows == len(wts)
        np.testing.assert_allclose(res.weights, wts, rtol=1e-12)
        np.testing.assert_allclose(res.response, mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.spread, spread, rtol=0, atol=1e-9)
        if m["final_value"] > 0:
            assert res.rise_time == pytest.approx(m["rise_time"], abs=1e-9)
            assert res.overshoot == pytest.approx(m["overshoot"], abs=1e-7)
        # Every window left out is one whose setpoint moved less than the activity floor.
        for w in res.windows:
            assert w["used"] == (w["activity"] > 0 and w["activity"] >= o["min_activity"])
        print(
            f"  {axis}: {res.n_windows} of {res.n_windows_total} windows of {o['window']:.2f} s at {1 / ts:.1f} Hz; "
            f"final value {res.final_value:.3f}, rise time {res.rise_time}, overshoot {res.overshoot}, "
            f"settling {res.settling_time}"
        )
