"""quadid.tune on bad input: typed exceptions, inputs never modified, no inf/NaN returned."""

import numpy as np
import pytest

from quadid import tune
from quadid.errors import (
    ConvergenceError,
    DTypeError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    UnstableSimulationError,
)
from quadid.sim import thesis_arx10105

TS = 0.004


@pytest.fixture
def arx():
    a, b = thesis_arx10105()
    return (a, b, TS)


def test_empty_and_inverted_bounds(arx):
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, bounds=[], population=4, generations=1)
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, bounds={"c1_kp": (5.0, 1.0)}, population=4, generations=1)
    with pytest.raises(ShapeError):
        tune.pid_cascade(arx, bounds=[(0, 1)] * 3, population=4, generations=1)
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, bounds={"c9_kp": (0, 1)}, population=4, generations=1)
    with pytest.raises(NonFiniteError):
        tune.pid_cascade(arx, bounds=[(0, np.nan)] * 4, population=4, generations=1)
    with pytest.raises(InvalidParameterError):
        tune.ga_minimize(lambda x: 0.0, [])
    with pytest.raises(InvalidParameterError):
        tune.ga_minimize(lambda x: 0.0, [(1.0, 0.0)])


@pytest.mark.parametrize("population", [0, 1, -3, 2.5, True])
def test_bad_population(arx, population):
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, population=population, generations=1)


def test_bad_ga_options(arx):
    for kw in (
        dict(elitism=25),
        dict(tournament=0),
        dict(crossover="uniform"),
        dict(mutation="flip"),
        dict(crossover_rate=2.0),
        dict(mutation_rate=-0.1),
    ):
        with pytest.raises(InvalidParameterError):
            tune.pid_cascade(arx, population=25, generations=1, margins=False, **kw)
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, cost="rms", population=4, generations=1)
    with pytest.raises(InvalidParameterError):
        tune.ga_minimize(lambda x: 0.0, [(0, 1)], colour="red")
    with pytest.raises(InvalidParameterError):
        tune.pid_cascade(arx, objective=42, population=4, generations=1)


def test_unstable_plant_that_no_candidate_stabilises():
    # Open-loop pole at z = 2 with a tiny input gain: no gain inside the bounds stabilises it.
    plant = (np.array([1.0, -2.0]), np.array([0.0, 1e-3]), TS)
    with pytest.raises(UnstableSimulationError) as ei:
        tune.pid_cascade(plant, population=6, generations=2, margins=False)
    assert np.isfinite(ei.value.max_pole_radius) and ei.value.max_pole_radius > 1
    with pytest.raises(UnstableSimulationError):
        tune.pid_cascade(plant, population=6, generations=2, margins=False, objective=lambda g: 1.0)
    with pytest.raises(UnstableSimulationError) as ei:
        tune.simulate_cascade(plant, tune.THESIS_ID_GAINS, 1.0)
    assert ei.value.max_pole_radius > 1


def test_unstable_gains_are_reported_not_returned(arx):
    a, b, ts = arx
    with pytest.raises(UnstableSimulationError) as ei:
        tune.simulate_cascade(arx, tune.THESIS_ID_GAINS, 10.0, sign=1.0)  # wrong loop sign
    assert ei.value.max_pole_radius > 1
    # allow_unstable shows a run that has not diverged yet; a long one diverges and raises.
    short = tune.simulate_cascade(arx, tune.THESIS_ID_GAINS, 0.2, sign=1.0, allow_unstable=True)
    assert not short.stable and np.all(np.isfinite(short.angle))
    with pytest.raises(UnstableSimulationError):
        tune.simulate_cascade(arx, tune.THESIS_ID_GAINS, 200.0, sign=1.0, allow_unstable=True)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_gains(arx, bad):
    g = dict(tune.THESIS_ID_GAINS, c2_kd=bad)
    with pytest.raises(NonFiniteError):
        tune.simulate_cascade(arx, g, 1.0)
    with pytest.raises(NonFiniteError):
        tune.margins(arx, g)
    with pytest.raises(NonFiniteError):
        tune.pid_cascade(arx, initial=[g], population=4, generations=1)


def test_bad_gain_dicts(arx):
    for g in (
        {"c1_kp": 1.0},
        {"c1_kp": 1, "c2_kp": 1, "c3": 1},
        {"k1": 1.0, "k2": 1.0, "k3": 0.0},
        [1, 2, 3, 4],
        {"c1_kp": "a", "c2_kp": 1},
    ):
        with pytest.raises(InvalidParameterError):
            tune.simulate_cascade(arx, g, 1.0)


def test_bad_plants(arx):
    a, b, ts = arx
    g = tune.THESIS_ID_GAINS
    with pytest.raises(InvalidParameterError):  # direct feedthrough inside the loop
        tune.simulate_cascade((a, np.r_[0.1, b[1:]], ts), g, 1.0)
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade((a, b, 0.0), g, 1.0)
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade((np.r_[0.0, a[1:]], b, ts), g, 1.0)
    with pytest.raises(NonFiniteError):
        tune.simulate_cascade((np.r_[a[:-1], np.nan], b, ts), g, 1.0)
    with pytest.raises(DTypeError):
        tune.simulate_cascade((a.astype(bool), b, ts), g, 1.0)
    with pytest.raises(InvalidParameterError):  # zero steady-state gain: sign cannot be inferred
        tune.simulate_cascade((np.array([1.0, -0.5]), np.array([0.0, 1.0, -1.0]), ts), g, 1.0)
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade("model.json", g, 1.0)
    with pytest.raises(ShapeError):
        tune.simulate_cascade((a, b), g, 1.0)
    import control

    with pytest.raises(InvalidParameterError):  # continuous model without ts
        tune.simulate_cascade(control.tf([1.0], [1.0, 1.0]), g, 1.0)
    with pytest.raises(ShapeError):  # MIMO
        tune.plant_polynomials(control.ss(np.eye(2) * -1, np.eye(2), np.eye(2), np.zeros((2, 2))), ts=TS)


def test_bad_references_and_disturbances(arx):
    g = tune.THESIS_ID_GAINS
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade(arx, g, 1.0, reference="sine")
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade(arx, g, -1.0)
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade(arx, g, 1.0, period=0.0)
    with pytest.raises(NonFiniteError):
        tune.simulate_cascade(arx, g, reference=np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ShapeError):
        tune.simulate_cascade(arx, g, 1.0, disturbance=np.zeros(3))
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade(arx, g, 1.0, u_limit=-1.0)
    with pytest.raises(InvalidParameterError):
        tune.simulate_cascade(arx, g, 1.0, d_cutoff_hz=1000.0)  # above Nyquist (125 Hz)


def test_inputs_are_not_modified(arx):
    a, b, ts = arx
    a0, b0 = a.copy(), b.copy()
    r = np.zeros(500)
    r[5:] = 1.0
    r0 = r.copy()
    d = np.linspace(0, 1, 500)
    d0 = d.copy()
    g = dict(tune.THESIS_ID_GAINS)
    g0 = dict(g)
    tune.simulate_cascade((a, b, ts), g, reference=r, disturbance=d)
    tune.pid_cascade((a, b, ts), population=4, generations=1, reference=r, disturbance=d, initial=[g], margins=False)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(b, b0)
    np.testing.assert_array_equal(r, r0)
    np.testing.assert_array_equal(d, d0)
    assert g == g0
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    A0 = A.copy()
    tune.lqr(A, [[0.0], [1.0]], np.eye(2), 1.0, ts=TS)
    np.testing.assert_array_equal(A, A0)


def test_lqr_bad_input():
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    Q, R = np.eye(2), np.eye(1)
    with pytest.raises(ShapeError):
        tune.lqr(np.ones((2, 3)), B, Q, R)
    with pytest.raises(ShapeError):
        tune.lqr(A, np.ones((3, 1)), Q, R)
    with pytest.raises(ShapeError):
        tune.lqr(A, B, np.eye(3), R)
    with pytest.raises(InvalidParameterError):
        tune.lqr(A, B, Q, np.array([[0.0]]))
    with pytest.raises(InvalidParameterError):
        tune.lqr(A, B, np.diag([1.0, -1.0]), R)
    with pytest.raises(InvalidParameterError):
        tune.lqr(A, B, np.array([[1.0, 2.0], [0.0, 1.0]]), R)
    with pytest.raises(NonFiniteError):
        tune.lqr(A, B, np.diag([np.nan, 1.0]), R)
    with pytest.raises(InvalidParameterError):
        tune.lqr(A, B, Q, R, ts=0.0)
    with pytest.raises(InvalidParameterError):
        tune.lqr(A, B, Q, R, ts=TS, method="tustin")
    # Uncontrollable unstable mode: no stabilising Riccati solution.
    with pytest.raises(ConvergenceError):
        tune.lqr(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]), Q, R)


def test_bryson_and_forms_bad_input():
    with pytest.raises(InvalidParameterError):
        tune.bryson([0.35, 0.0], [20])
    with pytest.raises(InvalidParameterError):
        tune.bryson([0.35], [-1])
    with pytest.raises(ShapeError):
        tune.bryson([0.35, 1.55], [20], alpha=[1.0])
    with pytest.raises(NonFiniteError):
        tune.bryson([np.nan], [1.0])
    from quadid.errors import TooShortError

    with pytest.raises(TooShortError):
        tune.bryson([], [1.0])
    with pytest.raises(InvalidParameterError):
        tune.bryson([1.0], [1.0], rho=0.0)
    with pytest.raises(InvalidParameterError):
        tune.controllable_canonical([1.0, 2.0, 3.0], [1.0, 1.0])
    with pytest.raises(InvalidParameterError):
        tune.controllable_canonical([1.0], [2.0])
    with pytest.raises(InvalidParameterError):
        tune.hover_axis(0.0)
    with pytest.raises(InvalidParameterError):
        tune.hover_axis(float("nan"))


def test_python_objective_bad_values_are_rejected_not_ranked(arx):
    # An objective that returns NaN or None for some candidates: those are never chosen.
    def f(x):
        return None if x[0] < 0 else (float("nan") if x[1] < 0 else float(x @ x))

    r = tune.ga_minimize(f, [(-1, 1), (-1, 1)], population=20, generations=10, seed=1)
    assert r["best"][0] >= 0 and r["best"][1] >= 0 and np.isfinite(r["cost"])
    with pytest.raises(ConvergenceError):
        tune.ga_minimize(lambda x: None, [(0, 1)], population=4, generations=1)


def test_load_rejects_wrong_kind(tmp_path):
    with pytest.raises(InvalidParameterError):
        tune.TuneResult.from_dict({"schema": "quadid/1", "kind": "poly_model"})


def test_cli_bad_input(tmp_path, capsys):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    assert tune.cli_main([str(p)]) == 2
    p.write_text('{"a": [1, -0.5], "b": [0.5, 1.0], "ts": 0.004}')
    assert tune.cli_main([str(p), "--population", "4", "--generations", "1"]) == 2
    assert "InvalidParameterError" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tune.cli_main([str(p), "--bounds", "1-2"])
