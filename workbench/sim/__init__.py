"""Time integration and (later) closed-loop simulation."""

from workbench.sim.integrate import open_loop, rk4_step

__all__ = ["open_loop", "rk4_step"]
