"""State-feedback controller from an LQR design (with optional integral action)."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from workbench.control.lqr import StateFeedback
from workbench.models.base import Model, TrimPoint, heading_transform
from workbench.numerics.memo import Memo
from workbench.sim.protocol import CompiledLaw, Controller, StepInfo

__all__ = ["LqrController", "reference_matrix"]


def reference_matrix(model: Model) -> np.ndarray:
    """E with x_ref = x_trim + E r: moves the model's reference states only."""
    E = np.zeros((model.nx, len(model.reference_states)))
    for column, name in enumerate(model.reference_states):
        E[model.index(name), column] = 1.0
    return E


class LqrController(Controller):
    """u = u_trim − K_x (x − x_ref) − K_z z, z_{k+1} = z_k + dt C_int (x_k − x_ref,k), sampled (ZOH).

    Parameters
    ----------
    model : Model
        The model the design was made on (for the reference map).
    design : StateFeedback
        Any linear gain (an LQR, a per-plane design, ...).
    sample_hz : float, optional
        Controller rate [Hz]. Default: the design's own rate, or 100 Hz for a continuous design
        (which is then implemented sampled, as on the robot).
    """

    def __init__(self, model: Model, design: StateFeedback, sample_hz: float | None = None):
        if sample_hz is None:
            sample_hz = 100.0 if design.dt_s is None else 1.0 / design.dt_s
        if not sample_hz > 0:
            raise ValueError(f"sample_hz: must be > 0, got {sample_hz!r}")
        self.design = design
        self.dt_s = 1.0 / sample_hz
        self._E = reference_matrix(model)
        self._C = design.C_int
        self._model = model
        self._heading = None if model.heading is None else model.index(model.heading[0])
        self._z = np.zeros(self._C.shape[0])

    @property
    def trim(self) -> TrimPoint:
        """The design's operating point."""
        return self.design.trim

    def reset(self, x0: np.ndarray) -> None:
        """Zero the integral state."""
        self._z = np.zeros(self._C.shape[0])

    def step(self, t: float, x: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """One sample of the law (used when the loop is not compiled)."""
        start = time.perf_counter()
        d = self.design
        x_ref = d.trim.x + self._E @ np.asarray(ref, float)
        err = np.asarray(x, float) - x_ref
        full = np.concatenate([err, self._z])
        if self._heading is not None:
            full = heading_transform(self._model, x[self._heading], full.size) @ full
        u = d.trim.u - d.K @ full
        self._z = self._z + self.dt_s * (self._C @ err)
        return u, StepInfo(solve_time_s=time.perf_counter() - start)

    def compiled_law(self) -> CompiledLaw:
        """The same law as a CasADi function of (x, z, r, theta)."""
        d = self.design
        nx, nu, nz = d.n_plant, d.K.shape[0], self._C.shape[0]
        values = np.concatenate([
            d.K_state.ravel(order="F"), d.K_integral.ravel(order="F"), d.trim.x, d.trim.u,
        ])
        # The reference map, integral rows and heading frame are baked into the function: they
        # are part of its key (by value, so the key also groups cases into one compiled loop).
        heading = None if self._heading is None else (self._model.layout, self._model.heading)
        key = ("lqr", nx, nu, nz, self.dt_s, self._E.shape, self._E.tobytes(), self._C.tobytes(),
               heading)
        heading_model = self._model if self._heading is not None else None
        # One CasADi function per law structure and process: gains are inputs, not constants.
        fn = _LAWS.get(key, lambda: _build_law(nx, nu, nz, self.dt_s, self._E, self._C,
                                               heading_model))
        return CompiledLaw(function=fn, theta=values, c0=np.zeros(nz), structure=key)


_LAWS = Memo("LQR laws")


def _build_law(nx, nu, nz, dt_s, E, C, heading_model) -> ca.Function:
    x = ca.SX.sym("x", nx)
    z = ca.SX.sym("z", nz)
    r = ca.SX.sym("r", E.shape[1])
    theta = ca.SX.sym("theta", nu * nx + nu * nz + nx + nu)
    Kx = ca.reshape(theta[: nu * nx], nu, nx)
    Kz = ca.reshape(theta[nu * nx : nu * (nx + nz)], nu, nz)
    x_trim = theta[nu * (nx + nz) : nu * (nx + nz) + nx]
    u_trim = theta[nu * (nx + nz) + nx :]
    err = x - (x_trim + ca.DM(E) @ r)
    full = ca.vertcat(err, z)
    if heading_model is not None:
        yaw = x[heading_model.index(heading_model.heading[0])]
        full = heading_transform(heading_model, yaw, nx + nz, module=ca) @ full
    u = u_trim - ca.horzcat(Kx, Kz) @ full if nz else u_trim - Kx @ full
    z_next = z + dt_s * (ca.DM(C) @ err) if nz else z
    return ca.Function("lqr_law", [x, z, r, theta], [u, z_next], ["x", "c", "r", "theta"], ["u", "c_next"])
