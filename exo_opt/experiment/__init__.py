"""Experiment design for calibrations: which recording makes the parameters identifiable.

* :mod:`exo_opt.experiment.fisher` — Fisher information of a calibration's MAP problem per
  candidate sample (same weights, priors and scaling as the calibration; exact derivatives
  through loop closures from the engine's CasADi model).
* :mod:`exo_opt.experiment.criteria` — D / A / E / target criteria of an information matrix.
* :mod:`exo_opt.experiment.selection` — sample selection from a candidate pool: greedy
  D-optimal (the FIGAROH-style baseline), relaxed (IPOPT over weights) and exact exchange.
* :mod:`exo_opt.experiment.trajectory` — smooth Fourier joint paths optimized by IPOPT under
  joint ranges, a speed limit and a duration.
* :mod:`exo_opt.experiment.sweep` — closed chains: the multi-sine sweep of a synthetic
  recording optimized by IPOPT with the loops closed at every pose (simultaneous form), inside
  the joint ranges and away from the loops' reach.
* :mod:`exo_opt.experiment.design` — the ``design-experiment`` run: design, prediction,
  experiment.json, trajectory.csv and figures.
"""
