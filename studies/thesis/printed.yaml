# Every number the thesis prints for the results reproduced in results/thesis, copied from the
# thesis "Preliminary study for the design of a Ballbot", cited by section. Values only: the workbench's
# numbers come from the saved results of the studies in this folder (workbench reproduce).
source: "Preliminary study for the design of a Ballbot (master's thesis), chapters 3-7"
open_loop_poles:      # "4.1.3 Open-Loop Analysis" (inside ch. 5), Fig. 5.1
  location: "§5.1 (printed as 4.1.3)"
  values: [0, -16.5687, 3.1737, -2.0665]
unstable_pole_text:
  location: "§5.1 text"
  value: 3.173
controllability_matrix:  # decimal commas in the source
  location: "§5.1.1"
  rows:
    - [0, 10.15, -156.99, 2571.55]
    - [0, 2571.55, 82.06, -1401.02]
    - [10.15, -156.99, 2571.55, -42566.4]
    - [-5.30, 82.06, -1401.0, 23128.87]
controllability_rank: {location: "§5.1.1", value: 4}
bryson_first:
  location: "§5.4"
  Q_diag: [1, 32.828063, 1, 8.2070158, 1]    # 1, 180²/(10π)², 1, 180²/(20π)², 1
  R: 0.0011111111                            # 1/30²
K_first:  {location: "§5.4", values: [-5.75, -208, -6.02, -46.23, -3.16]}
bryson_improved:
  location: "§7.3"
  Q_diag: [1, 3.6475626, 1, 0.9118906, 6000]  # 1, 180²/(30π)², 1, 180²/(60π)², 6e3
  R: 0.0011111111
K_improved: {location: "§7.3", values: [-86.5, -834, -38, 223, -100]}
com_limit_m: {location: "§6.2", value: 0.9,
              quote: "At other constant parameters we find a limit of L=0.9 m where from there the system becomes unstable"}
friction_torque_Nm: {location: "§4.2.4", value: 2.0, quote: "a difference of near 2 Nm"}
table_7_1:             # first controller (5.4), velocity steps held 8 s
  location: "Table 7.1"
  rows:
    "1": {settling_time_s: 4.2, pitch_overshoot_deg: 2.1, peak_torque_Nm: 8}
    "3": {settling_time_s: 4.8, pitch_overshoot_deg: 7.3, peak_torque_Nm: 21}
    "5": {settling_time_s: 5.0, pitch_overshoot_deg: 12.8, peak_torque_Nm: 35}
  maxima: {settling_time_s: 6, pitch_overshoot_deg: 10, peak_torque_Nm: 30}
qualitative:
  mass: {location: "§6.1",
         quote: "an increase in mass negatively influences the stability of the system i.e. a longer settling time and a larger overshoot"}
  com: {location: "§6.2",
        quote: "for an increase in the COM distance the velocity tracking presents a more pronounced oscillation with higher overshoots"}
  slope: {location: "§6.3",
          quote: "with an increase in pending it will be more difficult to stabilize the Ballbot"}
  trapezoids: {location: "§7.2", quote: "in the three cases the requirements are met"}
