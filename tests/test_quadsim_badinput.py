"""Bad input to the simulator raises typed errors and leaves inputs untouched."""

import numpy as np
import pytest

import quadid.quadsim as qs
from quadid.errors import DTypeError, InvalidParameterError, NonFiniteError, QuadidError, ShapeError, UnstableSimulationError


@pytest.mark.parametrize(
    "bad",
    [
        {"mass": -1.0},
        {"inertia": [0.0124, 0.0, 0.0281]},
        {"kt": float("nan")},
        {"motor_tau": 0.0},
        {"ktau": -1e-6},
        {"inertia": [1, 2]},
        {"nonsense": 1.0},
    ],
)
def test_bad_parameters(bad):
    with pytest.raises((InvalidParameterError, ShapeError)):
        qs.QuadParams(**bad)
    with pytest.raises((InvalidParameterError, ShapeError)):
        qs.prbs_experiment("roll", params=bad, periods=1)


def test_bad_simulate_inputs_and_no_mutation():
    pwm = np.full((25, 4), 1500.0)
    keep = pwm.copy()
    with pytest.raises(ShapeError):
        qs.simulate(0.2, pwm=pwm[:10])
    pwm_nan = pwm.copy()
    pwm_nan[3, 1] = np.nan
    with pytest.raises(NonFiniteError):
        qs.simulate(0.1, pwm=pwm_nan)
    with pytest.raises(DTypeError):
        qs.simulate(0.1, pwm=pwm.astype(bool))
    with pytest.raises(InvalidParameterError):
        qs.simulate(-1.0)
    with pytest.raises(InvalidParameterError):
        qs.simulate(0.1, dt=0.0015)
    with pytest.raises(InvalidParameterError):
        qs.simulate(0.1, mount="nowhere")
    with pytest.raises(InvalidParameterError):
        qs.simulate(0.1, sensors={"noise_scale": -1})
    with pytest.raises(InvalidParameterError):
        qs.simulate(0.1, wind={"gust_std": [1, 1, 1], "gust_tau": 0.0})
    qs.simulate(0.1, pwm=pwm)
    np.testing.assert_array_equal(pwm, keep)


def test_bad_recipe_arguments():
    with pytest.raises(InvalidParameterError):
        qs.prbs_experiment("sideways")
    with pytest.raises(InvalidParameterError):
        qs.prbs_experiment(5)
    with pytest.raises(InvalidParameterError):
        qs.prbs_experiment("roll", amplitude=0.0)
    with pytest.raises(InvalidParameterError):
        qs.accel_session(1)
    with pytest.raises(InvalidParameterError):
        qs.mag_session(0.0)
    with pytest.raises(InvalidParameterError):
        qs.balancing_runs(pwm=900.0, duration=0.1)
    with pytest.raises(InvalidParameterError):
        qs.motor_step(1300.0, 1300.0)
    with pytest.raises(InvalidParameterError):
        qs.bifilar_run("roll", b=0.7, length=0.6)
    with pytest.raises(InvalidParameterError):
        qs.pendulum_run(length=-1)


def test_divergence_is_reported():
    # Wrong-signed rate gains on the rig drive the loop unstable.
    with pytest.raises((UnstableSimulationError, QuadidError)):
        qs.prbs_experiment("roll", gains=[[5.0, -1.3, 0.0, -0.025]] * 3, periods=20, nbits=10, mount="free")
