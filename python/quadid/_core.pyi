"""Type stubs of the compiled module quadid._core (checked by mypy.stubtest in CI)."""

from collections.abc import Sequence
from os import PathLike
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

__version__: str

__all__ = [
    "_AnfisStream",
    "_Complementary",
    "_Ekf",
    "_KalmanFilter",
    "_Madgwick",
    "_Mahony",
    "__version__",
    "_trigger_panic",
    "anfis_eval",
    "anfis_init",
    "anfis_narx_simulate",
    "anfis_select",
    "anfis_train",
    "arx_fit",
    "batch_arx",
    "batch_sweep",
    "batch_worker_count",
    "batch_hash_file",
    "batch_json_array",
    "arx_sweep",
    "calib_accelerometer",
    "calib_apply_affine",
    "calib_barometric_altitude",
    "calib_gyro",
    "calib_magnetometer",
    "calib_static_intervals",
    "cascade_objective",
    "cascade_poles",
    "cascade_reference",
    "cascade_simulate",
    "cascade_tune",
    "chi2_sf",
    "excitation_order",
    "filters_complementary",
    "filters_ekf",
    "filters_madgwick",
    "filters_mahony",
    "fit_percent",
    "freq_etfe",
    "freq_poly_response",
    "freq_poly_response_mc",
    "freq_reference",
    "freq_spa",
    "ga_minimize",
    "greybox_affine",
    "greybox_bifilar",
    "greybox_hover_ss",
    "greybox_origin_fit",
    "greybox_pendulum_g",
    "greybox_period",
    "greybox_step",
    "iv4_fit",
    "iv_fit",
    "loop_metrics",
    "norm_ppf",
    "pem_fit",
    "pem_sweep",
    "poly_predict",
    "logs_detect",
    "logs_fill_columns",
    "logs_log_count",
    "logs_read_log",
    "logs_write_dataflash",
    "logs_write_ulog",
    "prbs",
    "prbs_design",
    "predict",
    "quadsim_accel_session",
    "quadsim_balancing",
    "quadsim_bifilar",
    "quadsim_hover",
    "quadsim_mag_session",
    "quadsim_motor_step",
    "quadsim_limits",
    "quadsim_params",
    "quadsim_pendulum",
    "quadsim_prbs",
    "quadsim_rate_tf",
    "quadsim_simulate",
    "quadsim_thrust_stand",
    "resid",
    "rig_run",
    "simulate",
    "step_metrics",
    "step_response",
    "thesis_arx10105",
    "vib_amplitude_spectrum",
    "vib_apply_sos",
    "vib_band_rms",
    "vib_binned_spectrogram",
    "vib_cutoff_rule",
    "vib_detect_clipping",
    "vib_estimate_rotor",
    "vib_filter_advice",
    "vib_harmonics",
    "vib_lowpass_coeffs",
    "vib_magnitude",
    "vib_notch_coeffs",
    "vib_peaks",
    "vib_periodogram",
    "vib_spectrogram",
    "vib_strength",
    "vib_welch",
]

# calib.rs
def calib_static_intervals(
    acc: NDArray[np.float64],
    gyro: NDArray[np.float64] | None = None,
    window: int = 100,
    threshold: float | None = None,
    gyro_threshold: float | None = None,
    factor: float = 3.0,
    init: int | None = None,
    min_len: int = 100,
) -> dict[str, Any]: ...
def calib_accelerometer(
    means: NDArray[np.float64], g: float = 1.0, model: str = "9", saturation: float | None = None, max_iter: int = 200
) -> dict[str, Any]: ...
def calib_gyro(
    rotations: Sequence[NDArray[np.float64]], angles: NDArray[np.float64], ts: float, bias: NDArray[np.float64]
) -> dict[str, Any]: ...
def calib_magnetometer(
    points: NDArray[np.float64],
    field_norm: float = 1.0,
    min_coverage: float = 0.3,
    max_rel_residual: float = 0.25,
    max_axis_ratio: float = 20.0,
    refine: bool = True,
    max_iter: int = 200,
    caller_owned: bool = False,
) -> dict[str, Any]: ...
def calib_apply_affine(
    raw: NDArray[np.float64], offset: NDArray[np.float64], matrix: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def calib_barometric_altitude(
    p: NDArray[np.float64], p0: float, temperature: float | None = None, h0: float = 0.0
) -> NDArray[np.float64]: ...

# errors.rs
def _trigger_panic() -> None: ...

# filters.rs
def filters_complementary(
    gyro: NDArray[np.float64],
    acc: NDArray[np.float64],
    ts: float,
    beta: float,
    acc_lowpass: float | None = None,
    gyro_lowpass: float | None = None,
    gyro_highpass: float | None = None,
    dt: NDArray[np.float64] | None = None,
    tau: float | None = None,
) -> NDArray[np.float64]: ...
def filters_ekf(
    gyro: NDArray[np.float64],
    acc: NDArray[np.float64],
    ts: float,
    mag: NDArray[np.float64] | None = None,
    q0: NDArray[np.float64] | None = None,
    gyro_noise: float = 0.005,
    bias_noise: float = 1e-5,
    acc_noise: float = 0.05,
    mag_noise: float = 0.1,
    p0_q: float = 0.1,
    p0_bias: float = 0.01,
    estimate_bias: bool = True,
    dt: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def filters_mahony(
    gyro: NDArray[np.float64],
    acc: NDArray[np.float64],
    ts: float,
    mag: NDArray[np.float64] | None = None,
    q0: NDArray[np.float64] | None = None,
    kp: float = 1.0,
    ki: float = 0.3,
    dt: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]: ...
def filters_madgwick(
    gyro: NDArray[np.float64],
    acc: NDArray[np.float64],
    ts: float,
    mag: NDArray[np.float64] | None = None,
    q0: NDArray[np.float64] | None = None,
    beta: float = 0.1,
    dt: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]: ...

@final
class _Complementary:
    def __new__(
        cls,
        ts: float,
        beta: float,
        acc_lowpass: float | None = None,
        gyro_lowpass: float | None = None,
        gyro_highpass: float | None = None,
        tau: float | None = None,
    ) -> _Complementary: ...
    def step(self, gyro: Sequence[float], acc: Sequence[float], dt: float | None = None) -> tuple[float, float]: ...

@final
class _Ekf:
    def __new__(
        cls,
        ts: float,
        q0: NDArray[np.float64] | None = None,
        gyro_noise: float = 0.005,
        bias_noise: float = 1e-5,
        acc_noise: float = 0.05,
        mag_noise: float = 0.1,
        p0_q: float = 0.1,
        p0_bias: float = 0.01,
        estimate_bias: bool = True,
    ) -> _Ekf: ...
    def step(
        self, gyro: Sequence[float], acc: Sequence[float], mag: Sequence[float] | None = None, dt: float | None = None
    ) -> tuple[float, float, float, float]: ...
    @property
    def bias(self) -> tuple[float, float, float]: ...

@final
class _Mahony:
    def __new__(cls, ts: float, q0: NDArray[np.float64] | None = None, kp: float = 1.0, ki: float = 0.3) -> _Mahony: ...
    def step(
        self, gyro: Sequence[float], acc: Sequence[float], mag: Sequence[float] | None = None, dt: float | None = None
    ) -> tuple[float, float, float, float]: ...

@final
class _Madgwick:
    def __new__(cls, ts: float, q0: NDArray[np.float64] | None = None, beta: float = 0.1) -> _Madgwick: ...
    def step(
        self, gyro: Sequence[float], acc: Sequence[float], mag: Sequence[float] | None = None, dt: float | None = None
    ) -> tuple[float, float, float, float]: ...

@final
class _KalmanFilter:
    def __new__(
        cls,
        a: NDArray[np.float64],
        b: NDArray[np.float64],
        c: NDArray[np.float64],
        q: NDArray[np.float64],
        r: NDArray[np.float64],
        x0: NDArray[np.float64],
        p0: NDArray[np.float64],
    ) -> _KalmanFilter: ...
    def step(self, y: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def filter(self, y: NDArray[np.float64], u: NDArray[np.float64] | None = None) -> NDArray[np.float64]: ...
    @property
    def x(self) -> NDArray[np.float64]: ...
    @property
    def P(self) -> NDArray[np.float64]: ...

# greybox.rs
def greybox_origin_fit(x: NDArray[np.float64], y: NDArray[np.float64]) -> dict[str, Any]: ...
def greybox_affine(x: NDArray[np.float64], y: NDArray[np.float64]) -> dict[str, Any]: ...
def greybox_step(
    t: NDArray[np.float64], y: NDArray[np.float64], t_step: float | None = None, tail: float = 0.2
) -> dict[str, Any]: ...
def greybox_period(x: NDArray[np.float64], fs: float) -> dict[str, Any]: ...
def greybox_bifilar(
    mass: float, b: float, length: float, periods: Sequence[float], g: float, sigmas: Sequence[float]
) -> dict[str, Any]: ...
def greybox_pendulum_g(length: float, periods: Sequence[float], sigmas: Sequence[float]) -> dict[str, Any]: ...
def greybox_hover_ss(
    mass: float, inertia: Sequence[float], g: float, mass_std: float, inertia_std: Sequence[float]
) -> dict[str, Any]: ...

# ident.rs
def arx_fit(
    ys: Sequence[NDArray[np.float64]],
    us: Sequence[NDArray[np.float64]],
    na: int,
    nb: Sequence[int],
    nk: Sequence[int],
    check_excitation: bool = True,
    force_qr: bool = False,
) -> dict[str, Any]: ...
def iv_fit(
    ys: Sequence[NDArray[np.float64]],
    us: Sequence[NDArray[np.float64]],
    na: int,
    nb: Sequence[int],
    nk: Sequence[int],
    iterations: int = 1,
) -> dict[str, Any]: ...
def arx_sweep(
    ys: Sequence[NDArray[np.float64]],
    us: Sequence[NDArray[np.float64]],
    na: Sequence[int],
    nb: Sequence[int],
    nk: Sequence[int],
    val_ys: Sequence[NDArray[np.float64]] | None = None,
    val_us: Sequence[NDArray[np.float64]] | None = None,
    criterion: str = "aic",
    require_stable: bool = True,
) -> dict[str, Any]: ...
def simulate(
    a: NDArray[np.float64], b: Sequence[NDArray[np.float64]], u: NDArray[np.float64], init: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def pem_fit(
    ys: Sequence[NDArray[np.float64]],
    us: Sequence[NDArray[np.float64]],
    na: int,
    nb: Sequence[int],
    nc: int,
    nd: int,
    nf: Sequence[int],
    nk: Sequence[int],
    init: NDArray[np.float64] | None = None,
    max_iter: int = 100,
    tol: float = 1e-18,
    tol_step: float = 1e-10,
) -> dict[str, Any]: ...
def iv4_fit(
    ys: Sequence[NDArray[np.float64]], us: Sequence[NDArray[np.float64]], na: int, nb: Sequence[int], nk: Sequence[int]
) -> dict[str, Any]: ...
def poly_predict(
    a: NDArray[np.float64],
    b: Sequence[NDArray[np.float64]],
    c: NDArray[np.float64],
    d: NDArray[np.float64],
    f: Sequence[NDArray[np.float64]],
    y: NDArray[np.float64],
    u: NDArray[np.float64],
    horizon: int | None = None,
) -> NDArray[np.float64]: ...
def pem_sweep(
    ys: Sequence[NDArray[np.float64]],
    us: Sequence[NDArray[np.float64]],
    structures: Sequence[tuple[int, int, int, int, int, int]],
    val_ys: Sequence[NDArray[np.float64]] | None = None,
    val_us: Sequence[NDArray[np.float64]] | None = None,
    max_iter: int = 100,
) -> dict[str, Any]: ...
def predict(
    a: NDArray[np.float64],
    b: Sequence[NDArray[np.float64]],
    y: NDArray[np.float64],
    u: NDArray[np.float64],
    horizon: int | None = None,
) -> NDArray[np.float64]: ...
def resid(
    es: Sequence[NDArray[np.float64]], us: Sequence[NDArray[np.float64]], max_lag: int, confidence: float
) -> dict[str, Any]: ...
def prbs(nbits: int, clock: int, amplitude: float, n_samples: int, state: int) -> NDArray[np.float64]: ...
def prbs_design(tau_min: float, tau_max: float, ts: float, ratio: float) -> dict[str, Any]: ...
def excitation_order(u: NDArray[np.float64], max_order: int | None = None) -> int: ...
def fit_percent(y: NDArray[np.float64], yhat: NDArray[np.float64], t0: int) -> float: ...
def chi2_sf(x: float, dof: float) -> float: ...
def norm_ppf(p: float) -> float: ...
def freq_poly_response(
    a: NDArray[np.float64],
    b: Sequence[NDArray[np.float64]],
    nb: Sequence[int],
    nk: Sequence[int],
    f: Sequence[NDArray[np.float64]],
    b_offset: Sequence[int],
    f_offset: Sequence[int],
    n_params: int,
    w: NDArray[np.float64],
    cov: NDArray[np.float64] | None = None,
) -> dict[str, Any]: ...
def freq_poly_response_mc(
    a: NDArray[np.float64],
    b: Sequence[NDArray[np.float64]],
    nb: Sequence[int],
    nk: Sequence[int],
    f: Sequence[NDArray[np.float64]],
    b_offset: Sequence[int],
    f_offset: Sequence[int],
    theta: NDArray[np.float64],
    w: NDArray[np.float64],
    cov: NDArray[np.float64],
    n_draws: int,
    seed: int,
) -> dict[str, Any]: ...
def freq_spa(
    y: NDArray[np.float64], u: NDArray[np.float64], w: NDArray[np.float64], gamma: int, window: str
) -> dict[str, Any]: ...
def freq_etfe(y: NDArray[np.float64], u: NDArray[np.float64], smoothing: int) -> dict[str, Any]: ...
def freq_reference(
    r: NDArray[np.float64],
    u: NDArray[np.float64],
    y: NDArray[np.float64],
    fs: float,
    window: str = "hann",
    nperseg: int | None = None,
    noverlap: int | None = None,
    nfft: int | None = None,
    detrend: str = "constant",
) -> dict[str, Any]: ...
def step_response(
    setpoints: Sequence[NDArray[np.float64]],
    outputs: Sequence[NDArray[np.float64]],
    ts: float,
    window: int,
    overlap: float,
    taper: float,
    response: int,
    reg: float,
    min_activity: float,
    settle_band: float,
) -> dict[str, Any]: ...

# logs.rs
def logs_detect(data: bytes) -> str | None: ...
def logs_fill_columns(td: dict[str, Any], names: list[str], runs: list[Any]) -> None: ...
def logs_read_log(
    data: bytes | NDArray[np.uint8],
    index: int,
    topics: Sequence[str] | None = None,
    fields: dict[str, Sequence[str]] | None = None,
) -> dict[str, Any]: ...
def logs_log_count(data: bytes | NDArray[np.uint8]) -> int: ...
def logs_write_ulog(
    path: str,
    start_timestamp: int,
    topics: list[Any],
    parameters: Sequence[tuple[str, Any]],
    info: Sequence[tuple[str, Any]],
    messages: Sequence[tuple[int, int, int | None, str]],
    dropouts: Sequence[tuple[int, int]],
    sync_every: int,
) -> int: ...
def logs_write_dataflash(
    path: str,
    start_timestamp: int,
    messages: list[Any],
    parameters: Sequence[tuple[str, float]],
    texts: Sequence[tuple[int, str]],
) -> int: ...

# quadsim.rs
def quadsim_limits() -> dict[str, int]: ...
def quadsim_params(params: Any | None = None) -> dict[str, Any]: ...
def quadsim_rate_tf(axis: int, damping: float, params: Any | None = None, ts: float = 0.004) -> dict[str, Any]: ...
def quadsim_simulate(
    ticks: int,
    mount: str = "free",
    axis: int = 0,
    damping: Sequence[float] | None = None,
    params: Any | None = None,
    sensors: Any | None = None,
    wind: Any | None = None,
    init: Any | None = None,
    pwm: NDArray[np.float64] | None = None,
    reference: NDArray[np.float64] | None = None,
    excitation: NDArray[np.float64] | None = None,
    throttle: Sequence[float] | None = None,
    altitude: float | None = None,
    gains: Sequence[Sequence[float]] | None = None,
    fsw: Any | None = None,
    dt: float = 0.001,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_prbs(
    axis: int = 0,
    mount: str = "single_axis",
    damping: float | None = None,
    gains: Sequence[Sequence[float]] | None = None,
    nbits: int = 9,
    clock: int = 8,
    amplitude: float = 40.0,
    periods: int = 2,
    settle: float = 1.0,
    params: Any | None = None,
    sensors: Any | None = None,
    calibrated: bool = True,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_accel_session(
    n_orient: int = 24, hold: float = 2.0, transition: float = 1.0, sensors: Any | None = None, seed: int = 0
) -> dict[str, Any]: ...
def quadsim_mag_session(
    duration: float = 60.0, fs: float = 50.0, sensors: Any | None = None, seed: int = 0
) -> dict[str, Any]: ...
def quadsim_balancing(
    pwm: float | None = None,
    duration: float = 10.0,
    fs: float = 1000.0,
    before: Sequence[float] | None = None,
    after: Sequence[float] | None = None,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_hover(
    duration: float = 30.0,
    z_ref: float = 1.0,
    wind: Any | None = None,
    gains: Sequence[Sequence[float]] | None = None,
    params: Any | None = None,
    sensors: Any | None = None,
    calibrated: bool = True,
    reference: NDArray[np.float64] | None = None,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_thrust_stand(
    levels: Sequence[float],
    settle: float = 1.0,
    hold: float = 2.0,
    motor: int = 0,
    noise: Sequence[float] = ...,
    params: Any | None = None,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_motor_step(
    pwm0: float = 1300.0,
    pwm1: float = 1700.0,
    t_step: float = 0.5,
    duration: float = 2.0,
    noise: float = 2.0,
    params: Any | None = None,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_bifilar(
    axis: int = 0,
    b: float = 0.15,
    length: float = 0.6,
    theta0: float = 0.0873,
    zeta: float = 0.003,
    duration: float = 40.0,
    fs: float = 100.0,
    noise: Sequence[float] = ...,
    params: Any | None = None,
    seed: int = 0,
) -> dict[str, Any]: ...
def quadsim_pendulum(
    length: float = 0.6,
    theta0: float = 0.0873,
    zeta: float = 0.003,
    duration: float = 40.0,
    fs: float = 100.0,
    noise: Sequence[float] = ...,
    g: float = 9.81,
    seed: int = 0,
) -> dict[str, Any]: ...

# sim.rs
def rig_run(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ts: float,
    c1_kp: float,
    c2_kp: float,
    c2_ki: float,
    c2_kd: float,
    reference: NDArray[np.float64],
    excitation: NDArray[np.float64],
    sign: float | None = None,
    u_limit: float | None = None,
    process_noise: float = 0.0,
    sensor_noise: float = 0.0,
    seed: int = 0,
) -> dict[str, Any]: ...
def thesis_arx10105() -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

# tune.rs
def cascade_simulate(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ts: float,
    controller_kind: str,
    gains: Sequence[float],
    reference: NDArray[np.float64],
    disturbance: NDArray[np.float64] | None = None,
    sign: float | None = None,
    d_cutoff_hz: float | None = None,
    u_limit: float | None = None,
) -> dict[str, Any]: ...
def cascade_poles(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ts: float,
    controller_kind: str,
    gains: Sequence[float],
    sign: float | None = None,
    d_cutoff_hz: float | None = None,
) -> tuple[NDArray[np.float64], float]: ...
def cascade_reference(
    kind: str,
    n: int,
    ts: float,
    amplitude: float = 1.0,
    period: float = 5.0,
    t_step: float = 0.0,
    nbits: int = 7,
    clock: int = 1,
    state: int = 1,
) -> NDArray[np.float64]: ...
def loop_metrics(e: NDArray[np.float64], ts: float) -> dict[str, Any]: ...
def step_metrics(r: NDArray[np.float64], y: NDArray[np.float64], ts: float, band: float = 0.02) -> dict[str, Any] | None: ...
def cascade_tune(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ts: float,
    chromosome_kind: str,
    lower: Sequence[float],
    upper: Sequence[float],
    reference: NDArray[np.float64],
    disturbance: NDArray[np.float64] | None = None,
    sign: float | None = None,
    d_cutoff_hz: float | None = None,
    u_limit: float | None = None,
    cost: str = "itae",
    population: int = 25,
    generations: int = 20,
    elitism: int = 2,
    tournament: int = 3,
    crossover: str = "sbx",
    crossover_param: float | None = None,
    crossover_rate: float = 0.9,
    mutation: str = "polynomial",
    mutation_param: float | None = None,
    mutation_rate: float | None = None,
    seed: int = 0,
    target: float | None = None,
    stall_generations: int | None = None,
    initial: Sequence[Sequence[float]] = ...,
) -> dict[str, Any]: ...
def cascade_objective(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ts: float,
    chromosome_kind: str,
    genes: Sequence[float],
    reference: NDArray[np.float64],
    disturbance: NDArray[np.float64] | None = None,
    sign: float | None = None,
    d_cutoff_hz: float | None = None,
    u_limit: float | None = None,
    cost: str = "itae",
) -> float | None: ...
def ga_minimize(
    f: Any,
    lower: Sequence[float],
    upper: Sequence[float],
    population: int = 25,
    generations: int = 20,
    elitism: int = 2,
    tournament: int = 3,
    crossover: str = "sbx",
    crossover_param: float | None = None,
    crossover_rate: float = 0.9,
    mutation: str = "polynomial",
    mutation_param: float | None = None,
    mutation_rate: float | None = None,
    seed: int = 0,
    target: float | None = None,
    stall_generations: int | None = None,
    initial: Sequence[Sequence[float]] = ...,
) -> dict[str, Any]: ...

# vibration.rs
def vib_welch(
    x: NDArray[np.float64],
    fs: float,
    window: str | None = None,
    window_param: float | None = None,
    window_values: NDArray[np.float64] | None = None,
    nperseg: int | None = None,
    noverlap: int | None = None,
    nfft: int | None = None,
    detrend: str = "constant",
    scaling: str = "density",
    average: str = "mean",
) -> dict[str, Any]: ...
def vib_periodogram(
    x: NDArray[np.float64],
    fs: float,
    window: str | None = None,
    window_param: float | None = None,
    window_values: NDArray[np.float64] | None = None,
    nfft: int | None = None,
    detrend: str = "constant",
    scaling: str = "density",
) -> dict[str, Any]: ...
def vib_spectrogram(
    x: NDArray[np.float64],
    fs: float,
    window: str | None = None,
    window_param: float | None = None,
    window_values: NDArray[np.float64] | None = None,
    nperseg: int | None = None,
    noverlap: int | None = None,
    nfft: int | None = None,
    detrend: str = "constant",
    scaling: str = "density",
    mode: str = "psd",
) -> dict[str, Any]: ...
def vib_binned_spectrogram(
    x: NDArray[np.float64],
    by: NDArray[np.float64],
    edges: NDArray[np.float64],
    fs: float,
    window: str | None = None,
    window_param: float | None = None,
    window_values: NDArray[np.float64] | None = None,
    nperseg: int | None = None,
    noverlap: int | None = None,
    nfft: int | None = None,
    detrend: str = "constant",
    scaling: str = "density",
) -> dict[str, Any]: ...
def vib_amplitude_spectrum(
    x: NDArray[np.float64],
    fs: float,
    window: str | None = None,
    window_param: float | None = None,
    window_values: NDArray[np.float64] | None = None,
    detrend: str = "constant",
) -> dict[str, Any]: ...
def vib_strength(
    acc: NDArray[np.float64], fs: float, window: float = 5.0, remove_mean: bool = True, caller_owned: bool = False
) -> dict[str, Any]: ...
def vib_magnitude(x: NDArray[np.float64]) -> NDArray[np.float64]: ...
def vib_peaks(
    f: NDArray[np.float64],
    pxx: NDArray[np.float64],
    max_peaks: int = 5,
    min_snr: float = 10.0,
    fmin: float | None = None,
    fmax: float | None = None,
    scaling: str = "density",
) -> list[Any]: ...
def vib_harmonics(
    f: NDArray[np.float64],
    pxx: NDArray[np.float64],
    f0: float,
    n: int = 5,
    scaling: str = "density",
    fmin: float | None = None,
    fmax: float | None = None,
) -> list[Any]: ...
def vib_estimate_rotor(
    f: NDArray[np.float64],
    pxx: NDArray[np.float64],
    n: int = 5,
    min_snr: float = 10.0,
    fmin: float | None = None,
    fmax: float | None = None,
    scaling: str = "density",
) -> float | None: ...
def vib_band_rms(f: NDArray[np.float64], pxx: NDArray[np.float64], lo: float, hi: float) -> float: ...
def vib_filter_advice(
    freqs: Sequence[float],
    values: Sequence[float],
    widths: Sequence[float],
    fs: float,
    bandwidth: float | None = None,
    lowpass_ratio: float = 0.5,
    min_notch_width: float = 0.0,
    max_notches: int = 3,
) -> dict[str, Any]: ...
def vib_cutoff_rule(cutoff: float, bandwidth: float, fs: float) -> dict[str, Any]: ...
def vib_notch_coeffs(f0: float, q: float, fs: float) -> tuple[list[float], list[float]]: ...
def vib_lowpass_coeffs(fc: float, fs: float, q: float) -> tuple[list[float], list[float]]: ...
def vib_apply_sos(x: NDArray[np.float64], sos: Sequence[Sequence[float]]) -> NDArray[np.float64]: ...
def vib_detect_clipping(
    x: NDArray[np.float64], limit: float | None = None, rel_tol: float = 1e-9, min_run: int = 3
) -> list[Any]: ...

# batch.rs
def batch_arx(
    ys: Sequence[Sequence[NDArray[np.float64]]],
    us: Sequence[Sequence[NDArray[np.float64]]],
    na: int,
    nb: Sequence[int],
    nk: Sequence[int],
    check_excitation: bool = True,
    force_qr: bool = False,
    workers: int = 0,
) -> list[Any]: ...
def batch_sweep(
    ys: Sequence[Sequence[NDArray[np.float64]]],
    us: Sequence[Sequence[NDArray[np.float64]]],
    na: Sequence[int],
    nb: Sequence[int],
    nk: Sequence[int],
    val_ys: Sequence[Sequence[NDArray[np.float64]]] | None = None,
    val_us: Sequence[Sequence[NDArray[np.float64]]] | None = None,
    criterion: str = "aic",
    require_stable: bool = True,
    workers: int = 0,
) -> list[Any]: ...
def batch_worker_count(requested: int, n_sets: int) -> int: ...
def batch_hash_file(path: str | PathLike[str]) -> str: ...
def batch_json_array(a: NDArray[np.float64]) -> str: ...
def anfis_init(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    init: str,
    kind: str,
    mfs: Sequence[int],
    order: int,
    radius: float,
    clusters: int,
    exponent: float,
    max_iter: int,
    tol: float,
    seed: int,
) -> dict[str, Any]: ...
def anfis_train(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    x_check: NDArray[np.float64] | None,
    y_check: NDArray[np.float64] | None,
    kind: str,
    mfs: Sequence[NDArray[np.float64]],
    rules: Sequence[Sequence[int]],
    order: int,
    epochs: int,
    goal: float,
    step: float,
    grow: float,
    shrink: float,
) -> dict[str, Any]: ...
def anfis_eval(
    kind: str,
    mfs: Sequence[NDArray[np.float64]],
    rules: Sequence[Sequence[int]],
    order: int,
    consequents: NDArray[np.float64],
    x: NDArray[np.float64],
) -> NDArray[np.float64]: ...
def anfis_narx_simulate(
    kind: str,
    mfs: Sequence[NDArray[np.float64]],
    rules: Sequence[Sequence[int]],
    order: int,
    consequents: NDArray[np.float64],
    y_lags: Sequence[int],
    u_lags: Sequence[Sequence[int]],
    y: NDArray[np.float64],
    u: NDArray[np.float64],
    t0: int,
) -> NDArray[np.float64]: ...
def anfis_select(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    x_check: NDArray[np.float64],
    y_check: NDArray[np.float64],
    method: str,
    max_inputs: int,
    mfs: int,
    kind: str,
    order: int,
    epochs: int,
    step: float,
) -> dict[str, Any]: ...

@final
class _AnfisStream:
    def __new__(
        cls,
        kind: str,
        mfs: Sequence[NDArray[np.float64]],
        rules: Sequence[Sequence[int]],
        order: int,
        consequents: NDArray[np.float64],
    ) -> _AnfisStream: ...
    def step(self, x: NDArray[np.float64]) -> float: ...
