//! Vibration analysis: spectra, vibration strength, peaks and harmonics, filter advice,
//! biquad notch / low-pass, accelerometer clipping (THESIS ch. 3.4 and 5.4).
//!
//! Owns: frequency-domain and amplitude figures of vibration and the filter advice drawn from them.
//! Leaves to others: attitude filtering ([`crate::filters`]), simulated vibration ([`crate::quadsim`]).
//!
//! - [`spectral`]: Welch PSD, periodogram, spectrogram (also binned against a second signal),
//!   amplitude spectrum; definitions and numbers of `scipy.signal`.
//! - [`strength`](mod@strength): ACC_xyz = sqrt(ax^2 + ay^2 + az^2) (eq 3.33) with per-window mean, RMS,
//!   peak, peak-to-peak, crest factor and kurtosis.
//! - [`peaks`]: dominant peaks, rotor harmonics, band RMS.
//! - [`filter`]: filter advice (eq 5.2 cut-off rule, notch placement) and biquads.
//! - [`clipping`]: samples stuck at the sensor range.
//! - [`fft`]: cached real-FFT plans and the spectral windows.

pub mod clipping;
pub mod fft;
pub mod filter;
pub mod peaks;
pub mod spectral;
pub mod strength;

pub use clipping::{detect_clipping, ClipReport};
pub use fft::Window;
pub use filter::{cutoff_rule, filter_advice, Biquad, CutoffRule, FilterAdvice, NotchAdvice};
pub use peaks::{band_rms, estimate_rotor, find_peaks, harmonics, harmonics_in_band, Harmonic, Peak, PeakOptions, MAX_LINES};
pub use spectral::{
    amplitude_spectrum, binned_spectrogram, periodogram, spectrogram, welch, Average, BinnedSpectrogram, Detrend, Mode, Psd, Scaling,
    SegmentOptions, Spectrogram,
};
pub use strength::{magnitude, strength, strength_interleaved, Strength};
