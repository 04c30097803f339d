"""Linear analysis at an operating point: poles, zeros, controllability, observability."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.models.base import Model, TrimPoint

__all__ = [
    "LinearAnalysis",
    "Observability",
    "analyze_linear",
    "ball_angle_output",
    "complex_pairs",
    "observability",
    "pbh_margin",
    "sensor_outputs",
]


@dataclass(frozen=True)
class LinearAnalysis:
    """Linearized model and its structural properties.

    Attributes
    ----------
    trim : TrimPoint
        Operating point.
    E : numpy.ndarray
        Generalized mass matrix at the operating point.
    A, B : numpy.ndarray
        Jacobians of the dynamics.
    C_theta : numpy.ndarray, shape (1, nx)
        Output row of the absolute ball angle θ (the quantity the thesis's zeros refer to).
    eigenvalues : numpy.ndarray
        Open-loop poles [rad/s].
    zeros : numpy.ndarray
        Transmission zeros of torque → θ [rad/s].
    controllability_rank : int
        Rank of [B, AB, ..., A^(n-1)B] (SVD with numpy's default tolerance).
    controllable : bool
        Full rank.
    pbh_margin : float
        Distance to uncontrollability: min over poles λ of σ_min([A − λI, B]) / ‖[A, B]‖₂
        (0 = uncontrollable; a scale-free conditioning figure, unlike the rank).
    observability : dict of str to Observability
        For each sensor set of :func:`sensor_outputs`.
    """

    trim: TrimPoint
    E: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C_theta: np.ndarray
    eigenvalues: np.ndarray
    zeros: np.ndarray
    controllability_rank: int
    controllable: bool
    pbh_margin: float
    observability: dict


@dataclass(frozen=True)
class Observability:
    """Observability of (A, C) for one sensor set.

    Attributes
    ----------
    outputs : tuple of str
        What is measured.
    rank : int
        Rank of [C; CA; ...; CA^(n-1)].
    observable : bool
    pbh_margin : float
        min over poles λ of σ_min([A − λI; C]) / ‖[A; C]‖₂ (0 = unobservable).
    """

    outputs: tuple[str, ...]
    rank: int
    observable: bool
    pbh_margin: float


def complex_pairs(values) -> list[list[float]]:
    """Complex numbers as JSON-ready [re, im] pairs (poles, zeros) [rad/s]."""
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(values)]


def observability(A: np.ndarray, C: np.ndarray, outputs: tuple[str, ...]) -> Observability:
    """Rank and PBH margin of the observability of (A, C) (by duality with controllability)."""
    import control as ct  # here, not at import: python-control takes a second to import

    rank = int(np.linalg.matrix_rank(ct.obsv(A, C)))
    return Observability(tuple(outputs), rank, rank == A.shape[0], pbh_margin(A.T, C.T))


def sensor_outputs(model: Model) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
    """Sensor sets of a ballbot: motor encoders only, IMU only, and both.

    Encoders measure the ball angle relative to the body (θ − ψ); the IMU measures the body pitch
    and pitch rate.
    """
    enc = np.array(ball_angle_output(model)[:1], dtype=float)  # the absolute ball angle θ
    enc[0, model.index("psi")] -= 1.0
    imu = np.zeros((2, model.nx))
    imu[0, model.index("psi")] = 1.0
    imu[1, model.index("psi_dot")] = 1.0
    return {
        "encoders": (("ball_angle_relative",), enc),
        "imu": (("pitch", "pitch_rate"), imu),
        "encoders+imu": (("ball_angle_relative", "pitch", "pitch_rate"), np.vstack([enc, imu])),
    }


def ball_angle_output(model: Model) -> np.ndarray:
    """Rows C with y = C x the outputs integral action integrates (planar: the absolute ball
    rotation θ [rad]; 3-D: θx, θy and the yaw ψz)."""
    return np.array(model.integral_outputs, dtype=float)


def pbh_margin(A: np.ndarray, B: np.ndarray) -> float:
    """Relative distance to uncontrollability by the Popov–Belevitch–Hautus test.

    Returns
    -------
    float
        ``min_λ σ_min([A − λI, B]) / ‖[A, B]‖₂`` over the eigenvalues λ of A (dimensionless).
    """
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    margins = [
        np.linalg.svd(np.hstack([A - lam * np.eye(n), B.astype(complex)]), compute_uv=False)[-1]
        for lam in np.linalg.eigvals(A)
    ]
    return float(min(margins) / scale) if scale > 0 else 0.0


def analyze_linear(model: Model, trim: TrimPoint | None = None) -> LinearAnalysis:
    """Linearize at a trim point and analyse the result.

    Parameters
    ----------
    model : Model
    trim : TrimPoint, optional
        Operating point (default: ``model.trim()``, the static equilibrium).

    Raises
    ------
    ValueError
        If the (default) trim failed.
    """
    trim = model.trim() if trim is None else trim
    if not trim.success:
        raise ValueError(f"no operating point to analyse: {trim.message}")
    import control as ct  # here, not at import: python-control takes a second to import

    A, B = model.linearize(trim.x, trim.u)
    C = ball_angle_output(model)
    siso = ct.ss(A, B, C, np.zeros((1, model.nu))) if model.nu == 1 else None
    zeros = np.sort_complex(siso.zeros()) if siso is not None else np.array([])
    rank = int(np.linalg.matrix_rank(ct.ctrb(A, B)))
    return LinearAnalysis(
        trim=trim,
        E=model.mass_matrix(trim.x),
        A=A,
        B=B,
        C_theta=C,
        eigenvalues=np.sort_complex(np.linalg.eigvals(A)),
        zeros=zeros,
        controllability_rank=rank,
        controllable=rank == model.nx,
        pbh_margin=pbh_margin(A, B),
        observability={name: observability(A, Cs, outputs)
                       for name, (outputs, Cs) in sensor_outputs(model).items()},
    )
