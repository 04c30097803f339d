"""Numerical building blocks below the simulator and the controllers: RK4 and its exact
sensitivities, JIT compilation of CasADi Functions, and the one memo of built objects."""

from workbench.numerics.jit import COMPILE_MODES, compile_function, have_compiler
from workbench.numerics.memo import Memo
from workbench.numerics.rk4 import rk4, rk4_sensitivity, rk4_step

__all__ = ["COMPILE_MODES", "Memo", "compile_function", "have_compiler", "rk4", "rk4_sensitivity",
           "rk4_step"]
