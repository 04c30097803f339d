"""The model record shared by every ballbot model, with linearization and trim."""

from __future__ import annotations

import math

import dataclasses
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from workbench.models.friction import FrictionModel, has_friction
from workbench.models.lagrange import MechanicalSystem
from workbench.params import BallbotParams, Drive, param_names

# The trim's continuation: slope and rolling speed scaled by these fractions in turn (see
# Model._continuation_solve), each a Newton solve to |residual| <= TRIM_ABSTOL.
TRIM_CONTINUATION = tuple(float(f) for f in np.linspace(0.1, 1.0, 10))
TRIM_ABSTOL = 1e-12

__all__ = ["Derivation", "FrictionForms", "Model", "ModelLayout", "TrimPoint", "TRIM_ABSTOL",
           "TRIM_CONTINUATION", "assemble_model",
           "bind_params", "heading_transform", "model_param_names", "model_symbols", "param_vector"]


def model_param_names() -> tuple[str, ...]:
    """Names of the symbolic parameter vector p: every BallbotParams field, then ``slope``."""
    return param_names() + ("slope",)


def param_vector(params: BallbotParams, slope_rad: float) -> np.ndarray:
    """Numeric parameter vector p in the order of :func:`model_param_names`."""
    values = [getattr(params, name) for name in param_names()]
    return np.array(values + [float(slope_rad)], dtype=float)


@dataclass(frozen=True)
class TrimPoint:
    """An equilibrium or steady rolling point.

    Attributes
    ----------
    x : numpy.ndarray
        State at the trim point (model state order).
    u : numpy.ndarray
        Input that holds it [N m].
    rolling_speed_rad_s : float
        Ball rolling rate θ̇ of the trim [rad/s] (0 for a static equilibrium).
    friction_torque_Nm : float
        Rolling-resistance torque on the ball at the trim [N m] (negative opposes forward rolling).
    success : bool
        Whether the root finder converged to a residual below 1e-9.
    residual : float
        Max-norm of the acceleration residual [rad/s^2].
    message : str
        Why it failed, if it did.
    """

    x: np.ndarray
    u: np.ndarray
    rolling_speed_rad_s: float
    friction_torque_Nm: float
    success: bool
    residual: float
    message: str = ""


@dataclass(frozen=True)
class ModelLayout:
    """The names that fix a model's sizes and meaning (known before anything is derived).

    Attributes
    ----------
    state_names, input_names : tuple of str
        State and input order.
    disturbance_names : tuple of str
        Order of the disturbance vector w of ``f_w_p`` (external forces) [N].
    reference_states : tuple of str
        The states a reference moves, positions then rates (planar: θ, θ̇; 3-D: θx, θy, ψz and
        their rates), with the other states held at their trim values.
    tilt_states : tuple of str
        The body tilt angles (fall detection watches these).
    integral_names : tuple of str
        Names of the integral states of integral action (``theta_int``, ...), one per position
        entry of ``reference_states``.
    """

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    reference_states: tuple[str, ...]
    tilt_states: tuple[str, ...]
    integral_names: tuple[str, ...]

    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return len(self.input_names)


@dataclass(frozen=True, eq=False)
class FrictionForms:
    """The rolling-resistance forms of a model that has friction terms.

    Attributes
    ----------
    f_smooth_p : casadi.Function
        ``(x, u, p) -> xdot`` with smooth friction, for gradient-based optimization.
    f_rolling_p : casadi.Function
        ``(x, u, p) -> xdot`` with the rolling branch of friction; used for linearization/trim.
    friction_torque_p : casadi.Function
        ``(x, u, p) -> torque`` rolling resistance acting on the ball in ``f_p`` [N m].
    rolling_friction_torque_p : casadi.Function
        ``(x, u, p) -> torque`` the same in the rolling form of ``f_rolling_p`` [N m].
    """

    f_smooth_p: ca.Function
    f_rolling_p: ca.Function
    friction_torque_p: ca.Function
    rolling_friction_torque_p: ca.Function


def _from_layout(name: str, doc: str) -> property:
    """A read-only view of one of the model layout's names."""
    return property(lambda self: getattr(self.layout, name), doc=doc)


@dataclass(frozen=True, eq=False)
class Model:
    """A ballbot model: named states and inputs plus compiled CasADi Functions.

    The ``*_p`` functions take the symbolic parameter vector ``p`` (see
    :func:`model_param_names`) as their last input, so sweeps evaluate them at new parameter
    values without rebuilding anything; ``f`` has this model's own values embedded.

    Attributes
    ----------
    name : str
        Model family, e.g. ``"planar"``.
    layout : ModelLayout
        State, input, disturbance, reference, tilt and integral names (also available directly:
        ``model.state_names`` etc.).
    integral_outputs : numpy.ndarray, shape (n_int, nx)
        Rows of the outputs that integral action integrates (the absolute ball angles, and the yaw
        in 3-D), in the order of the position entries of ``reference_states``.
    drive_rate_p : casadi.Function
        ``(x, p) -> rates``: the rate each input does work through (power = u·rate) [rad/s].
    input_gearing_p : casadi.Function
        ``(p) -> c``: input i is c_i times the torque on wheel i, and wheel i turns (relative to
        the body) at c_i times the input's rate (power is the same either side). Planar:
        c = −R_s/r_w (the input is the ball-equivalent torque); 3-D: c = 1 (the inputs are the
        wheel torques).
    heading : tuple or None
        ``(yaw_state, pairs)`` for models whose horizontal dynamics are the same in every heading
        (3-D): the state pairs that rotate like a horizontal vector with the yaw. A linear design
        made at yaw 0 is applied in the heading frame (errors rotated by −yaw). None: planar.
    param_names : tuple of str
        Order of the parameter vector ``p``.
    params : BallbotParams
        Physical parameters this record was built or re-valued with.
    slope_rad : float
        Floor slope γ [rad], floor descending in +x.
    drive : Drive
        The drives (torque limit per input) the loop saturates on and the MPC plans within.
    friction : FrictionModel
        Resolved friction form used by ``f`` (mode ``none`` for a model without friction terms).
    friction_forms : FrictionForms or None
        The smooth and rolling friction forms; None for a model without friction terms, whose
        dynamics are then those forms themselves (see :attr:`f_smooth_p`, :attr:`f_rolling_p`).
    p : numpy.ndarray
        Numeric parameter vector of ``params`` and ``slope_rad``.
    f_p : casadi.Function
        ``(x, u, p) -> xdot``, same with parameters as input.
    f_w_p : casadi.Function
        ``(x, u, w, p) -> xdot``, with external disturbance forces w.
    jacobian_p : casadi.Function
        ``(x, u, p) -> (A, B)`` Jacobians of ``f_rolling_p``.
    energy_p : casadi.Function
        ``(x, p) -> (kinetic, potential)`` [J].
    mass_matrix_p : casadi.Function
        ``(x, p) -> M`` generalized mass matrix (``E`` in the thesis).
    trim_map_p : casadi.Function
        ``(z, omega, p) -> (x, u)``: the state and input of a candidate trim with unknowns z
        (lean angles and torques) at rolling speed omega.
    trim_solver : casadi.Function
        Newton root finder for z.
    """

    name: str
    layout: ModelLayout
    integral_outputs: np.ndarray
    drive_rate_p: ca.Function
    input_gearing_p: ca.Function
    heading: tuple | None
    param_names: tuple[str, ...]
    params: BallbotParams
    slope_rad: float
    drive: Drive
    friction: FrictionModel
    friction_forms: FrictionForms | None
    p: np.ndarray
    f_p: ca.Function
    f_w_p: ca.Function
    jacobian_p: ca.Function
    energy_p: ca.Function
    mass_matrix_p: ca.Function
    trim_map_p: ca.Function
    trim_solver: ca.Function

    state_names = _from_layout("state_names", "State order.")
    input_names = _from_layout("input_names", "Input order.")
    disturbance_names = _from_layout("disturbance_names", "Disturbance order of ``f_w_p``.")
    reference_states = _from_layout("reference_states",
                                    "States a reference moves (positions, then rates).")
    tilt_states = _from_layout("tilt_states", "Body tilt angles.")
    integral_names = _from_layout("integral_names", "Integral states of integral action.")

    @functools.cached_property
    def f(self) -> ca.Function:
        """``(x, u) -> xdot``, this model's dynamics (friction in its simulation form), with
        its parameter values embedded; bound on first use (a sweep's models never need it)."""
        return bind_params(self.f_p, self.p)

    @property
    def f_smooth_p(self) -> ca.Function:
        """``(x, u, p) -> xdot`` for gradient-based optimization: smooth friction, or ``f_p``
        itself for a model without friction terms."""
        return self.f_p if self.friction_forms is None else self.friction_forms.f_smooth_p

    @property
    def f_rolling_p(self) -> ca.Function:
        """``(x, u, p) -> xdot`` for linearization and trim: the rolling branch of friction, or
        ``f_p`` itself for a model without friction terms."""
        return self.f_p if self.friction_forms is None else self.friction_forms.f_rolling_p

    def friction_torque(self, x: np.ndarray, u: np.ndarray, *, rolling: bool = False) -> float:
        """Rolling-resistance torque on the ball at (x, u) [N m]: the simulation form, or with
        ``rolling`` the rolling branch used by linearization and trim; 0 without friction terms."""
        if self.friction_forms is None:
            return 0.0
        forms = self.friction_forms
        fn = forms.rolling_friction_torque_p if rolling else forms.friction_torque_p
        return float(fn(np.asarray(x, float), np.asarray(u, float), self.p))

    nx = _from_layout("nx", "Number of states.")
    nu = _from_layout("nu", "Number of inputs.")

    def index(self, state_name: str) -> int:
        """Position of a state by name.

        Raises
        ------
        KeyError
            Naming the valid state names.
        """
        try:
            return self.state_names.index(state_name)
        except ValueError:
            raise KeyError(
                f"unknown state {state_name!r}; valid names: {', '.join(self.state_names)}"
            ) from None

    def state(self, **values: float) -> np.ndarray:
        """A state vector from named entries; unnamed states are zero."""
        x = np.zeros(self.nx)
        for name, value in values.items():
            x[self.index(name)] = value
        return x

    @property
    def nw(self) -> int:
        """Number of disturbance inputs."""
        return len(self.disturbance_names)

    def with_values(
        self, params: BallbotParams | None = None, *, slope: float | None = None,
        drive: Drive | None = None,
    ) -> "Model":
        """The same compiled model at other parameter values (nothing is re-derived).

        Parameters
        ----------
        params : BallbotParams, optional
            New physical parameters (default: unchanged).
        slope : float, optional
            New floor slope [rad] (default: unchanged).
        drive : Drive, optional
            New drives (default: unchanged).

        Raises
        ------
        ValueError
            If the model has no friction terms and the new parameters have friction.
        """
        new_params = self.params if params is None else params
        if self.friction.mode == "none" and has_friction(new_params):
            raise ValueError(
                "this model was built without friction terms (friction mode 'none'), so it cannot "
                "take friction coefficients; build it with friction='stick_slip' or 'smooth'"
            )
        new_slope = self.slope_rad if slope is None else float(slope)
        new_drive = self.drive if drive is None else drive
        if new_params is self.params and new_slope == self.slope_rad:
            return dataclasses.replace(self, drive=new_drive)
        p = param_vector(new_params, new_slope)
        return dataclasses.replace(self, params=new_params, slope_rad=new_slope, drive=new_drive, p=p)

    def input_gearing(self) -> np.ndarray:
        """c at this model's parameters: input i = c_i × wheel torque i (see
        ``input_gearing_p``), shape (nu,)."""
        return np.array(self.input_gearing_p(self.p)).ravel()

    def mass_matrix(self, x: np.ndarray | None = None) -> np.ndarray:
        """Generalized mass matrix at state x (default: the static trim point)."""
        x = self.trim().x if x is None else np.asarray(x, dtype=float)
        return np.array(self.mass_matrix_p(x, self.p))

    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy T + U [J] at state x."""
        kinetic, potential = self.energy_p(np.asarray(x, dtype=float), self.p)
        return float(kinetic) + float(potential)

    def trim(self, rolling_speed: float = 0.0) -> TrimPoint:
        """Equilibrium (rolling_speed = 0) or steady rolling point.

        Solves for the body lean and the holding torque at which the ball rolls at the constant
        rate ``rolling_speed`` [rad/s] with the body at a constant angle, including slope gravity,
        ball–body damping and rolling resistance (dynamic branch). Never raises: a slope the robot
        cannot stand on, for example, returns ``success=False`` with a message.
        """
        z, message = self._continuation_solve(float(rolling_speed))
        return self.trim_point(z, rolling_speed, message)

    def trim_point(self, z: np.ndarray, rolling_speed: float = 0.0, message: str = "") -> TrimPoint:
        """The trim point of the root finder's unknowns ``z`` (what :meth:`trim` found), with its
        residual and success; ``message`` says why a continuation stopped (z is NaN then)."""
        x_trim, u_trim = self.trim_map_p(z, rolling_speed, self.p)
        x_trim = np.array(x_trim).ravel()
        u_trim = np.array(u_trim).ravel()
        if np.all(np.isfinite(z)):
            xdot = np.array(self.f_rolling_p(x_trim, u_trim, self.p)).ravel()
            friction = self.friction_torque(x_trim, u_trim, rolling=True)
        else:
            xdot, friction = None, float("nan")
        return self.trim_record(x_trim, u_trim, xdot, friction, rolling_speed, message)

    def trim_record(self, x_trim: np.ndarray, u_trim: np.ndarray, xdot: np.ndarray | None,
                    friction: float, rolling_speed: float = 0.0, message: str = "") -> TrimPoint:
        """The TrimPoint of a candidate (x_trim, u_trim) whose rolling-form rates ``xdot`` and
        rolling friction torque [N m] are already evaluated (None: the root finder gave no
        finite unknowns); :meth:`trim_point` without its Function calls, for a caller that
        evaluates many candidates in one mapped call."""
        residual = float("inf") if xdot is None else float(np.max(np.abs(xdot[self.nx // 2 :])))
        success = bool(residual < 1e-9)
        if not success and not message:
            message = (
                f"no trim found (residual {residual:.3g}); on a slope this usually means the "
                "body cannot lean far enough to hold the robot"
            )
        return TrimPoint(x_trim, u_trim, float(rolling_speed), friction, success, residual, message)

    def _continuation_solve(self, rolling_speed: float) -> tuple[np.ndarray, str]:
        """Newton by continuation from the flat, resting robot (where the trim is z = 0).

        Slope and rolling speed are scaled together from 0 to their values so that each Newton
        solve starts next to its root; a plain Newton from z = 0 on a steep slope can land on a
        lean angle 2π away or on the hanging branch.
        """
        slope_index = self.param_names.index("slope")
        z = np.zeros(self.trim_solver.size1_in(0))
        reached = "none"
        for fraction in TRIM_CONTINUATION:
            p = self.p.copy()
            p[slope_index] *= fraction
            extra = np.concatenate([[fraction * rolling_speed], p])
            try:
                z = np.array(self.trim_solver(z, extra)).ravel()
            except RuntimeError:  # CasADi reports a failed Newton iteration this way
                return np.full_like(z, np.nan), (
                    f"no trim found: the continuation from the flat resting robot stopped after "
                    f"{reached} (the body cannot lean far enough to hold the robot there)"
                )
            reached = (
                f"slope {np.degrees(p[slope_index]):.4g} deg, "
                f"rolling speed {fraction * rolling_speed:.4g} rad/s"
            )
        return z, ""

    def __repr__(self) -> str:
        # The record holds a dozen compiled Functions: show what identifies the model instead.
        motor = "" if self.drive.motor is None else ", with a motor"
        return (f"Model({self.name!r}, states={self.state_names}, inputs={self.input_names}, "
                f"slope={math.degrees(self.slope_rad):g} deg, "
                f"torque_limit={self.drive.torque_limit_Nm:g} N m{motor})")

    def to_statespace(self, x0: np.ndarray | None = None, u0: np.ndarray | None = None):
        """The linearization as a python-control ``StateSpace`` with named signals.

        ẋ = A δx + B δu about (x0, u0) (default: the static trim, see :meth:`linearize`); the
        outputs are the states themselves (C = I, D = 0), named as the states, the inputs as the
        model's inputs — ready for ``control.feedback``, ``bode_plot`` or ``interconnect``.

        Returns
        -------
        control.StateSpace
        """
        import control as ct

        A, B = self.linearize(x0, u0)
        return ct.ss(A, B, np.eye(self.nx), np.zeros((self.nx, self.nu)),
                     states=list(self.state_names), inputs=list(self.input_names),
                     outputs=list(self.state_names), name=self.name)

    def linearize(
        self, x0: np.ndarray | None = None, u0: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians A = ∂f/∂x, B = ∂f/∂u.

        Parameters
        ----------
        x0, u0 : numpy.ndarray, optional
            Operating point. Default: the static trim point (upright on a flat floor, the leaning
            equilibrium on a slope). Friction enters through its rolling branch (see
            :mod:`workbench.models.friction`).

        Returns
        -------
        A : numpy.ndarray, shape (nx, nx)
        B : numpy.ndarray, shape (nx, nu)

        Raises
        ------
        ValueError
            If no operating point is given and the model has no static equilibrium.
        """
        if x0 is None or u0 is None:
            trim = self.trim()
            if not trim.success:
                raise ValueError(f"cannot linearize at the trim point: {trim.message}")
            x0 = trim.x if x0 is None else x0
            u0 = trim.u if u0 is None else u0
        A, B = self.jacobian_p(np.asarray(x0, float), np.asarray(u0, float), self.p)
        return np.array(A), np.array(B)


def heading_transform(model: "Model", yaw, n_total: int | None = None, module=np):
    """Matrix T rotating the heading pairs (and the first two integral states) by −yaw.

    Applied to a state error (plant states, then integral states), it gives the error in the
    heading frame, in which a design linearized at yaw 0 holds. Identity for planar models.
    """
    n_total = model.nx + len(model.integral_names) if n_total is None else n_total
    if model.heading is None:
        return module.eye(n_total) if module is np else ca.DM.eye(n_total)
    c, s = module.cos(yaw), module.sin(yaw)
    pairs = [(model.index(a), model.index(b)) for a, b in model.heading[1]]
    if n_total > model.nx:
        pairs.append((model.nx, model.nx + 1))  # the integrals of the two ball angles
    if module is np:
        T = np.eye(n_total)
        for i, j in pairs:
            T[i, i], T[i, j], T[j, i], T[j, j] = c, s, -s, c
        return T
    T = ca.SX.eye(n_total) if isinstance(yaw, ca.SX) else ca.MX.eye(n_total)
    for i, j in pairs:
        T[i, i], T[i, j], T[j, i], T[j, j] = c, s, -s, c
    return T


def bind_params(f_p: ca.Function, p: np.ndarray) -> ca.Function:
    """``(x, u) -> xdot`` with the numeric parameter vector p embedded."""
    x = ca.MX.sym("x", f_p.size1_in(0))
    u = ca.MX.sym("u", f_p.size1_in(1))
    return ca.Function("f", [x, u], [f_p(x, u, ca.DM(p))], ["x", "u"], ["xdot"])


@dataclass(frozen=True, eq=False)
class Derivation:
    """What a model builder derives symbolically, before the shared assembly.

    Attributes
    ----------
    system : MechanicalSystem
    x, u, p : casadi.SX
        State, input and parameter symbols.
    f_p, f_w_p : casadi.Function
        The simulation dynamics ``(x, u, p)`` and ``(x, u, w, p)``.
    drive_rates : casadi.SX
        The rate each input works through, an expression of (x, p) [rad/s].
    input_gearing : casadi.SX
        Input per wheel torque, an expression of p (see ``Model.input_gearing_p``).
    friction : FrictionModel
    friction_forms : FrictionForms or None
        None for a model without friction terms (``f_p`` is then its rolling and smooth form).
    trim : tuple of casadi.SX
        ``(unknowns z, rolling speed, state(z, speed), input(z))`` of a candidate trim.
    """

    system: MechanicalSystem
    x: ca.SX
    u: ca.SX
    p: ca.SX
    f_p: ca.Function
    f_w_p: ca.Function
    drive_rates: ca.SX
    input_gearing: ca.SX
    friction: FrictionModel
    friction_forms: FrictionForms | None
    trim: tuple


def model_symbols(layout: ModelLayout):
    """The symbols a model is derived in: ``(p, P, q, qd, u, w)``.

    p is the parameter vector (:func:`model_param_names` order) and P the same by name; q and qd
    the generalized coordinates and rates; u the inputs; w the disturbance forces.
    """
    names = model_param_names()
    p = ca.SX.sym("p", len(names))
    nq = layout.nx // 2
    return (p, {name: p[i] for i, name in enumerate(names)}, ca.SX.sym("q", nq),
            ca.SX.sym("qd", nq), ca.SX.sym("u", layout.nu), ca.SX.sym("w", len(layout.disturbance_names)))


def assemble_model(name: str, layout: ModelLayout, derived: Derivation, *,
                   integral_outputs: np.ndarray, heading: tuple | None, params: BallbotParams,
                   slope_rad: float, drive: Drive | None) -> Model:
    """The Model record of a derivation: what every model shares is built here.

    The Jacobians (of the rolling form), energies, mass matrix, drive rates and the trim root
    finder (its unknowns z give the state and input of a candidate trim at a rolling speed).
    """
    system, x, u, p = derived.system, derived.x, derived.u, derived.p
    f_p, friction_forms = derived.f_p, derived.friction_forms
    trim_unknowns, trim_speed, trim_state, trim_input = derived.trim
    rolling = f_p if friction_forms is None else friction_forms.f_rolling_p
    xdot_rolling = rolling(x, u, p)
    jacobian_p = ca.Function(
        "jacobian_p", [x, u, p], [ca.jacobian(xdot_rolling, x), ca.jacobian(xdot_rolling, u)],
        ["x", "u", "p"], ["A", "B"],
    )
    energy_p = ca.Function("energy_p", [x, p], [system.kinetic, system.potential], ["x", "p"],
                           ["T", "U"])
    mass_matrix_p = ca.Function("mass_matrix_p", [x, p], [system.mass_matrix], ["x", "p"], ["M"])
    drive_rate_p = ca.Function("drive_rate_p", [x, p], [derived.drive_rates], ["x", "p"], ["rates"])
    input_gearing_p = ca.Function("input_gearing_p", [p], [derived.input_gearing], ["p"], ["c"])
    trim_map_p = ca.Function("trim_map_p", [trim_unknowns, trim_speed, p], [trim_state, trim_input],
                             ["z", "w", "p"], ["x", "u"])
    nq = layout.nx // 2
    residual = rolling(trim_state, trim_input, p)[nq:]
    trim_equations = ca.Function("trim_equations", [trim_unknowns, ca.vertcat(trim_speed, p)],
                                 [residual])
    trim_solver = ca.rootfinder("trim_solver", "newton", trim_equations,
                                {"error_on_fail": True, "abstol": TRIM_ABSTOL, "max_iter": 50})
    p_value = param_vector(params, slope_rad)
    return Model(
        name=name,
        layout=layout,
        integral_outputs=integral_outputs,
        drive_rate_p=drive_rate_p,
        input_gearing_p=input_gearing_p,
        heading=heading,
        param_names=model_param_names(),
        params=params,
        slope_rad=float(slope_rad),
        drive=Drive() if drive is None else drive,
        friction=derived.friction,
        friction_forms=friction_forms,
        p=p_value,
        f_p=f_p,
        f_w_p=derived.f_w_p,
        jacobian_p=jacobian_p,
        energy_p=energy_p,
        mass_matrix_p=mass_matrix_p,
        trim_map_p=trim_map_p,
        trim_solver=trim_solver,
    )
