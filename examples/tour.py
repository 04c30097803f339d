"""A tour of the workbench from Python (what a notebook would do), run by the tests.

    python examples/tour.py

Builds the planar model at the thesis parameters, takes its linearization into python-control,
designs the thesis's integral LQR, simulates a velocity pulse on the nonlinear model and prints
the metrics — each object printed with its short summary.
"""

import control as ct
import numpy as np

import workbench as wb
from workbench.control.bryson import bryson_weights
from workbench.control.feedback import LqrController
from workbench.control.lqr import design_lqr
from workbench.sim.closed_loop import simulate
from workbench.sim.metrics import metrics
from workbench.sim.scenarios import VelocityPulse


def main() -> dict:
    model = wb.planar_model()
    print(model)
    plant = model.to_statespace()  # python-control, signals named after the model's
    print(f"open-loop poles: {np.sort_complex(ct.poles(plant)).round(3)}")
    Q, R = bryson_weights(model, None, integral=True)
    design = design_lqr(model, Q=Q, R=R, integral=True)
    print(design)
    run = simulate(model, LqrController(model, design), VelocityPulse(rate_rad_s=2.0))
    print(run)
    result = metrics(run)
    print(f"settling {result.settling_time_s:.3g} s, max pitch {result.max_pitch_deg:.3g} deg, "
          f"peak torque {result.peak_torque_Nm:.3g} N m")
    return {"poles": ct.poles(plant), "design": design, "run": run, "metrics": result}


if __name__ == "__main__":
    main()
