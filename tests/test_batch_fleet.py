"""A simulated fleet of rate-loop logs for the batch tests: several vehicles with known, slowly
drifting fourth-order roll dynamics, one vehicle with a fault part-way, and bad files."""

from __future__ import annotations

import os
from typing import Dict, List, Tuple

import numpy as np
from scipy.signal import lfilter

import quadid as qi

TS = 0.004  # 250 Hz
FAULT_VEHICLE = 2
FAULT_AT = 14  # the first log of the faulty vehicle after the fault


def plant(vehicle: int, k: int) -> Tuple[np.ndarray, np.ndarray]:
    """(a, b) of vehicle ``vehicle``'s roll rate loop at its ``k``-th flight: two complex pole
    pairs r e^{+-j w}, drifting by 0.01 % of the radius per flight; the faulty vehicle's gain
    drops by 40 % and its slow pole moves at flight FAULT_AT (a damaged propeller)."""
    r1 = (0.95 + 0.004 * vehicle) * (1.0 - 1e-4 * k)
    r2 = 0.6 + 0.02 * vehicle
    w1, w2 = 0.08 * (1 + 0.03 * vehicle), 0.5
    gain = 1.0 + 0.05 * vehicle
    if vehicle == FAULT_VEHICLE and k >= FAULT_AT:
        gain *= 0.6
        r1 *= 0.97
    a = np.convolve([1.0, -2 * r1 * np.cos(w1), r1 * r1], [1.0, -2 * r2 * np.cos(w2), r2 * r2])
    b0 = np.array([0.0, 0.02, 0.015])
    # Scale B so that the DC gain B(1)/A(1) equals `gain` x the nominal 1.
    b = b0 * gain * a.sum() / b0.sum()
    return a, b


def dc_gain(vehicle: int, k: int) -> float:
    a, b = plant(vehicle, k)
    return float(b.sum() / a.sum())


def flight(vehicle: int, k: int, n: int) -> Tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1000 * vehicle + k)
    # Random binary torque excitation held 1..6 samples.
    holds = rng.integers(1, 7, size=n)
    levels = rng.choice([-0.2, 0.2], size=n)
    u = np.repeat(levels, holds)[:n]
    a, b = plant(vehicle, k)
    e = 5e-5 * rng.standard_normal(n)
    y = lfilter(b, a, u) + lfilter([1.0], a, e)
    return u, y


def write_flight(path: str, u: np.ndarray, y: np.ndarray, info: Dict[str, object]) -> None:
    n = u.size
    t = 1_000_000 + 4000 * np.arange(n, dtype=np.uint64)
    uu = np.column_stack([u, 0.5 * u, 0.1 * u]).astype(np.float32)
    yy = np.column_stack([y, -0.5 * y, -0.1 * y]).astype(np.float32)
    qi.logs.write_ulog(path, {"vehicle_torque_setpoint": {"xyz": uu}, "vehicle_angular_velocity": {"xyz": yy}}, t, info=info)


def make_fleet(root: str, vehicles: int = 5, flights: int = 30, n: int = 1500) -> Dict[str, object]:
    """Writes the fleet under ``root``; returns {"good": [(path, vehicle, k)], "bad": {path: stage}}."""
    good: List[Tuple[str, int, int]] = []
    for v in range(vehicles):
        d = os.path.join(root, f"veh{v}")
        os.makedirs(d, exist_ok=True)
        for k in range(flights):
            u, y = flight(v, k, n)
            p = os.path.join(d, f"flight_{k:03d}.ulg")
            write_flight(p, u, y, {"sys_uuid": f"veh{v}", "time_ref_utc": 1_700_000_000 + 3600 * k, "ver_sw": "sim-1.0"})
            good.append((p, v, k))
    bad = os.path.join(root, "bad")
    os.makedirs(bad, exist_ok=True)
    stages = {}
    with open(good[0][0], "rb") as f:
        raw = f.read()
    p = os.path.join(bad, "truncated.ulg")
    with open(p, "wb") as f:
        f.write(raw[:40])
    # Cut inside the definitions: readable as far as it goes, but no rate-loop data.
    stages[p] = "extract"
    p = os.path.join(bad, "empty.ulg")
    open(p, "wb").close()
    stages[p] = "read"
    p = os.path.join(bad, "notes.txt")
    with open(p, "w") as f:
        f.write("these are flight notes, not a log\n" * 20)
    stages[p] = "read"
    p = os.path.join(bad, "battery_only.ulg")
    qi.logs.write_ulog(
        p, {"battery_status": {"voltage_v": np.full(500, 16.0, np.float32)}}, 1_000_000 + 4000 * np.arange(500, dtype=np.uint64)
    )
    stages[p] = "extract"
    p = os.path.join(bad, "no_excitation.ulg")
    write_flight(p, np.zeros(n), np.zeros(n), {"sys_uuid": "bench"})
    stages[p] = "fit"
    return {"good": good, "bad": stages}
