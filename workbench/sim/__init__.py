"""Closed-loop simulation: the controller protocol, scenarios, the loop, metrics, roll-outs."""

from workbench.sim.integrate import open_loop

__all__ = ["open_loop"]
