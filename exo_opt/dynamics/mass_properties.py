"""Mass properties from geometry: bars, cylinders and point masses written into a
Pinocchio model's bodies.

A straight bar from p0 to p1 (length L, rectangular cross-section width w in the plane of the
mechanism × thickness t along z, density ρ) has m = ρ L w t, its centre at the midpoint and,
about it in the bar frame (x along the bar, z out of the plane),

    I_xx = m (w² + t²)/12,   I_yy = m (L² + t²)/12,   I_zz = m (L² + w²)/12     [kg·m²].

A solid cylinder (diameter d, along the segment): m = ρ π d² L / 4,
I_xx = m d²/8, I_yy = I_zz = m (3 d²/4 + L²)/12. Sums are taken with Pinocchio's
``Inertia`` algebra (parallel-axis terms included). Units SI.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from exo_opt.errors import ModelError, UnknownName
from exo_opt.model.system import System


def _frame(p0, p1) -> pin.SE3:
    p0, p1 = (np.asarray(p, float).reshape(-1) for p in (p0, p1))
    p0 = np.pad(p0, (0, 3 - len(p0)))
    p1 = np.pad(p1, (0, 3 - len(p1)))
    u = p1 - p0
    L = float(np.linalg.norm(u))
    if L <= 0:
        raise ModelError("a bar or cylinder needs two distinct end points")
    x = u / L
    z = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return pin.SE3(np.column_stack([x, y, z]), 0.5 * (p0 + p1)), L


def bar(p0, p1, width: float, thickness: float, density: float) -> pin.Inertia:
    """Rectangular bar from p0 to p1 [m] (2 or 3 coordinates in the link frame), width [m]
    in the plane, thickness [m] along z, density [kg/m³]."""
    M, L = _frame(p0, p1)
    m = density * L * width * thickness
    I = np.diag([m * (width ** 2 + thickness ** 2) / 12, m * (L ** 2 + thickness ** 2) / 12,
                 m * (L ** 2 + width ** 2) / 12])
    return M.act(pin.Inertia(m, np.zeros(3), I))


def cylinder(p0, p1, diameter: float, density: float) -> pin.Inertia:
    """Solid cylinder from p0 to p1 [m], diameter [m], density [kg/m³]."""
    M, L = _frame(p0, p1)
    m = density * np.pi * diameter ** 2 * L / 4
    It = m * (3 * diameter ** 2 / 4 + L ** 2) / 12
    return M.act(pin.Inertia(m, np.zeros(3), np.diag([m * diameter ** 2 / 8, It, It])))


def point_mass(p, mass: float) -> pin.Inertia:
    """A point mass [kg] at p [m]."""
    p = np.pad(np.asarray(p, float).reshape(-1), (0, 3 - len(np.asarray(p).reshape(-1))))
    return pin.Inertia(mass, p, np.zeros((3, 3)))


def total(parts) -> pin.Inertia:
    """Sum of Pinocchio inertias expressed in one frame."""
    out = pin.Inertia.Zero()
    for p in parts:
        out = out + p
    return out


def set_link_inertia(system: System, link: str, inertia: pin.Inertia) -> None:
    """Replace the inertia of ``link`` (expressed in the link frame) in the system's Pinocchio
    model. The link must be the child body of a movable joint (links merged through fixed joints
    keep their parent's inertia)."""
    model = system.model
    fids = [i for i, f in enumerate(model.frames) if f.name == link and f.type == pin.FrameType.BODY]
    if not fids:
        raise UnknownName("link", link, sorted(f.name for f in model.frames if f.type == pin.FrameType.BODY))
    fr = model.frames[fids[0]]
    if fr.parentJoint == 0:
        raise ModelError(f"link '{link}' is fixed to the world; its inertia has no effect")
    if not np.allclose(fr.placement.homogeneous, np.eye(4)):
        raise ModelError(f"link '{link}' is attached through a fixed joint; set the inertia of its parent body")
    model.inertias[fr.parentJoint] = inertia
