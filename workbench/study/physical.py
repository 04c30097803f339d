"""The physical recovery limit of a study's robot in one of its scenarios (``recoverable``)."""

from __future__ import annotations

from workbench.control.recoverable import RecoveryMargin, recovery_margin
from workbench.models.base import Model
from workbench.numerics.memo import Memo

__all__ = ["scenario_recovery"]

# Several controllers share a sweep point and scenario: one OCP solve serves them all.
_SOLVED = Memo("physical recovery margins", max_entries=256)


def scenario_recovery(model: Model, scenario, fall_pitch_deg: float,
                      horizon_s: float = 3.0) -> RecoveryMargin:
    """Whether the robot can return to balance from the scenario's initial state.

    Parameters
    ----------
    model : Model
        The robot at the sweep point.
    scenario : ScenarioSpec
        Its initial state (and, for ``slope``, the floor) is what counts; references and pushes
        are not part of the question.
    fall_pitch_deg : float
        The study's fall bound [deg].
    horizon_s : float
        Horizon of the recovery OCP [s].
    """
    built = scenario.build()
    signals = built.signals(model, 0.02, model.trim().x)
    run = model if signals.slope_rad is None else model.with_values(slope=signals.slope_rad)
    key = (tuple(run.p), run.drive, tuple(signals.x0), fall_pitch_deg, horizon_s)
    return _SOLVED.get(key, lambda: recovery_margin(run, signals.x0, horizon_s=horizon_s,
                                                    fall_pitch_deg=fall_pitch_deg),
                       anchors=(run.f_smooth_p,))
