"""The pitch-sensor noise requirement measured on the nonlinear closed loop.

The thesis (3.1.2) asks for at least 70 % attenuation of measurement noise above 80 Hz. The
linear figure (:func:`workbench.control.requirements.noise_transfer_peak`) is the continuous
loop's |T(j2πf)| from pitch-sensor noise to the true pitch. Here the same quantity is measured:
white noise of ``noise_deg_rms`` is added to the pitch the controller reads at every sample of a
nonlinear run at ``sample_hz`` (Python loop: the law itself, the plant RK4 at ``sim.dt_s``), and
T̂(f) = S_nψ(f) / S_nn(f) is estimated from the noise and the true pitch by Welch's method
(``scipy.signal.csd``/``welch``, Hann windows of ``segment`` samples, half overlap). It sits
next to the continuous figure and the exact sampled loop's T(e^{jωT})
(:meth:`workbench.control.sampled.SampledLoop.measurement_response`), which the measurement must
match where the coherence is high (the loop is linear at this noise level).

Frequencies above the sample rate's Nyquist frequency are not measurable on a sampled loop: the
measurement reports the band it covers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.control.feedback import LqrController
from workbench.control.lqr import StateFeedback
from workbench.control.requirements import Requirements
from workbench.control.sampled import sampled_closed_loop
from workbench.models.base import Model
from workbench.sim.closed_loop import SimOptions, simulate
from workbench.sim.protocol import StepInfo
from workbench.sim.scenarios import InitialTilt

__all__ = ["NoiseResponse", "simulated_noise_response"]


@dataclass(frozen=True)
class NoiseResponse:
    """Noise-to-pitch gain of one design, three ways.

    Attributes
    ----------
    frequency_hz : numpy.ndarray
        Welch frequencies from ``requirement_hz`` up to Nyquist [Hz].
    simulated_gain, coherence : numpy.ndarray
        |T̂| measured on the nonlinear run, and the coherence of noise and pitch [-].
    sampled_gain : numpy.ndarray
        |T(e^{jωT})| of the exact sampled linear loop [-].
    continuous_gain : numpy.ndarray
        |T(j2πf)| of the continuous loop (the requirement table's figure) [-].
    requirement_hz, required_attenuation : float
        The requirement (thesis: 80 Hz, 70 %).
    simulated_attenuation, sampled_attenuation, continuous_attenuation : float
        1 − max gain over the band [-] (NaN when the band is empty).
    sample_hz : float
        Rate of the measured loop [Hz].
    torque_rms_Nm : float
        RMS of the torque the noise causes [N m] (3-D: of the wheel that sees most of it).
    """

    frequency_hz: np.ndarray
    simulated_gain: np.ndarray
    coherence: np.ndarray
    sampled_gain: np.ndarray
    continuous_gain: np.ndarray
    requirement_hz: float
    required_attenuation: float
    simulated_attenuation: float
    sampled_attenuation: float
    continuous_attenuation: float
    sample_hz: float
    torque_rms_Nm: float

    def as_dict(self) -> dict:
        """JSON-ready (lists)."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in vars(self).items()}


class _NoisyPitch(LqrController):
    """The LQR reading a pitch with additive noise (and remembering what it added)."""

    def __init__(self, model: Model, design: StateFeedback, sample_hz: float, noise: np.ndarray):
        super().__init__(model, design, sample_hz)
        self._noise = noise
        self._pitch = model.index(model.tilt_states[0])
        self._k = 0

    def reset(self, x0: np.ndarray) -> None:
        super().reset(x0)
        self._k = 0

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        seen = np.array(x, float)
        seen[self._pitch] += self._noise[self._k]
        self._k += 1
        return super().step(t, seen, ref)

    def compiled_law(self):
        return None  # the noise enters between sample and law: the Python loop


def _continuous_gain(model: Model, design: StateFeedback, frequency_hz: np.ndarray) -> np.ndarray:
    A, B, K = design.A, design.B, design.K
    i = model.index(model.tilt_states[0])
    Acl = A - B @ K
    inject = -B @ K[:, [i]]
    return np.array([abs(np.linalg.solve(2j * math.pi * f * np.eye(A.shape[0]) - Acl, inject)[i, 0])
                     for f in frequency_hz])


def _attenuation(gain: np.ndarray) -> float:
    return float(1.0 - np.max(gain)) if gain.size else math.nan


def simulated_noise_response(model: Model, design: StateFeedback,
                             requirements: Requirements | None = None, *,
                             sample_hz: float = 1000.0, noise_deg_rms: float = 0.05,
                             duration_s: float = 40.0, segment: int = 4096, seed: int = 0,
                             options: SimOptions | None = None) -> NoiseResponse:
    """Measure the noise-to-pitch gain of ``design`` on the nonlinear loop (module docstring).

    Parameters
    ----------
    model, design
        The plant and the linear gain (run as :class:`LqrController` at ``sample_hz``).
    requirements : Requirements, optional
        Where the band starts and what it needs (default: the thesis's 80 Hz, 70 %).
    sample_hz : float
        Loop rate of the measurement [Hz]; its Nyquist frequency ends the band.
    noise_deg_rms : float
        Standard deviation of the white pitch noise per sample [deg].
    duration_s : float
        Length of the run [s] (more: smoother estimate).
    segment : int
        Welch segment length [samples].
    seed : int
        Seed of the noise.
    """
    req = Requirements() if requirements is None else requirements
    n = int(round(duration_s * sample_hz))
    noise = np.random.default_rng(seed).standard_normal(n + 1) * math.radians(noise_deg_rms)
    controller = _NoisyPitch(model, design, sample_hz, noise)
    run = simulate(model, controller, InitialTilt(pitch_deg=0.0, duration_s=n / sample_hz),
                   options or SimOptions())
    pitch = run.state(model.tilt_states[0])
    # n_k enters u_k, which acts over [t_k, t_k+1): the response is ψ_{k+1} onward.
    x_in, y_out = noise[:n], pitch[1:n + 1] - np.mean(pitch[1:n + 1])
    from scipy import signal  # here, not at import: scipy.signal takes most of a second

    f, p_xy = signal.csd(x_in, y_out, fs=sample_hz, nperseg=segment)
    _, p_xx = signal.welch(x_in, fs=sample_hz, nperseg=segment)
    _, coherence = signal.coherence(x_in, y_out, fs=sample_hz, nperseg=segment)
    band = (f >= req.noise_frequency_hz) & (f < 0.5 * sample_hz)
    f_band = f[band]
    measured = np.abs(p_xy[band] / p_xx[band])
    loop = sampled_closed_loop(model, LqrController(model, design, sample_hz))
    i = model.index(model.tilt_states[0])
    # The sampled response from n_k to ψ_{k+1}: z times the map's (ψ_k per n_k).
    sampled = np.abs(loop.measurement_response(i, i, f_band)
                     * np.exp(2j * math.pi * f_band / sample_hz))
    continuous = _continuous_gain(model, design, f_band)
    return NoiseResponse(
        frequency_hz=f_band, simulated_gain=measured, coherence=coherence[band],
        sampled_gain=sampled, continuous_gain=continuous,
        requirement_hz=req.noise_frequency_hz, required_attenuation=req.noise_attenuation,
        simulated_attenuation=_attenuation(measured), sampled_attenuation=_attenuation(sampled),
        continuous_attenuation=_attenuation(continuous), sample_hz=sample_hz,
        torque_rms_Nm=float(np.max(np.std(run.u_cmd, axis=0))),
    )
