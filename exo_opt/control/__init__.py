"""Embeddable controllers: fixed-size steps in Python and as generated C, closed-loop studies.

- :mod:`.program` — :class:`StepProgram` (a controller step as CasADi functions + OSQP QPs)
  and :class:`PythonStep`;
- :mod:`.codegen` — C generation (CasADi + OSQP embedded code or the dense active-set
  solver), build, plain-C harness, stage timing,
  :class:`CStep`;
- :mod:`.finger` — finger- and exoskeleton-joint torque controllers (Agarwal eq. 8, 11; Yun
  eq. 7, 9, 10); :mod:`.finger_sim` — coupled finger–exoskeleton dynamics (eq. 13-14);
- :mod:`.hip_sea` — hip SEA controller (De Groof: PD + feed-forward + DOB, Tustin, smoothing,
  safety); :mod:`.hip_sim` — locked-output and pendulum studies;
- :mod:`.cable_tension` — the tension distribution as a controller step;
- :mod:`.discrete` — symbolic Tustin discretization and filters; :mod:`.metrics` — step
  response figures; :mod:`.report` — closed-loop results.
"""

from exo_opt.control.program import PythonStep, StepProgram
from exo_opt.signals.layout import Field, Layout

__all__ = ["Field", "Layout", "PythonStep", "StepProgram"]
