"""Rigid-body dynamics of URDF models: inverse dynamics, the joint-torque regressor, base
parameters and inertial/friction identification from joint-torque recordings.

- :mod:`exo_opt.dynamics.rigid_body`: :class:`RigidBodyModel` (Pinocchio, restricted to the
  actuated joints, the others locked), RNEA and the regressor τ = Y(q, q̇, q̈) π.
- :mod:`exo_opt.dynamics.closed_chain`: :class:`ClosedChainModel`, the same interface for a
  URDF with loop joints (τ_a = Tᵀ RNEA on the independent joints), and ``rigid_body_model``,
  which picks one of the two for a file.
- :mod:`exo_opt.dynamics.base_parameters`: base parameters by QR with column pivoting.
- :mod:`exo_opt.dynamics.pseudo_inertia`: pseudo-inertia matrices and their log-Cholesky
  parametrization (physical consistency).
- :mod:`exo_opt.dynamics.identification`: plain weighted least squares on the base regressor
  and the physically consistent estimate (CasADi/IPOPT).
- :mod:`exo_opt.dynamics.problem`: the ``rigid_body_identification`` problem kind.
- :mod:`exo_opt.dynamics.constrained`: forward dynamics of models with loop joints (rigid and
  compliant closures, prescribed inputs, Baumgarte-stabilized KKT system).
- :mod:`exo_opt.dynamics.mass_properties`, :mod:`exo_opt.dynamics.motion`: inertias from
  geometry, prescribed open-close motions.
- :mod:`exo_opt.dynamics.exofing`, :mod:`exo_opt.dynamics.exofing_problem`: the ExoFing
  multibody simulation with Velcro straps (``exofing_dynamics`` kind, ``exo-opt closed-loop``).
"""
