"""``hoapstack info``: the robot model at a glance.

Example::

    hoapstack info --json
"""

from __future__ import annotations

from hoapstack.calibration import load_calibration
from hoapstack.commands.common import print_json
from hoapstack.geometry import polygon_margin
from hoapstack.model import Hoap2Model


def register(sub) -> None:
    p = sub.add_parser("info", help="joints, limits, masses, CoM and support polygon",
                       description="Show the HOAP-2 model: joints with limits, link "
                                   "masses, total mass, and CoM and support polygon in the "
                                   "crouched stance.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--urdf", help="URDF to load (default: the robot's)")
    p.add_argument("--calibration", help="calibration file (default: the robot's)")
    p.set_defaults(func=run)


def summary(model: Hoap2Model, posture) -> dict:
    """The model's figures in the crouched stance, feet flat on z = 0."""
    base = model.standing_base(posture)
    com = model.com(posture, base)
    polygon = model.support_polygon(posture, base)
    masses = _link_masses(model)
    return {
        "joints": list(model.joint_names),
        "limits_rad": {n: [float(lo), float(hi)] for n, lo, hi in
                       zip(model.joint_names, model.lower, model.upper, strict=True)},
        "link_masses_kg": masses,
        "total_mass_kg": model.total_mass,
        "com_crouched_m": com.tolist(),
        "com_height_crouched_m": float(com[2]),
        "torso_height_crouched_m": float(base.translation[2]),
        "support_polygon_m": polygon.tolist(),
        "com_margin_crouched_m": polygon_margin(com, polygon),
    }


def _link_masses(model: Hoap2Model) -> dict[str, float]:
    """Mass of each joint's body [kg] (pinocchio folds the massless frame links into them)."""
    pm = model.pin_model
    out = {}
    for jid in range(1, pm.njoints):
        body = next(f.name for f in pm.frames if f.parentJoint == jid and f.type.name == "BODY")
        out[body] = float(pm.inertias[jid].mass)
    return out


def run(args) -> int:
    model = Hoap2Model(args.urdf)
    calibration = load_calibration(model.joint_names, args.calibration)
    info = summary(model, calibration.posture("crouched"))
    if args.json:
        print_json(info)
        return 0
    print(f"HOAP-2 model: {model.urdf_path}")
    print(f"{len(info['joints'])} joints (canonical order), limits [rad]:")
    for name, (lo, hi) in info["limits_rad"].items():
        print(f"  {name:18s} [{lo:+.4f}, {hi:+.4f}]")
    print("link masses [kg]:")
    for name, mass in info["link_masses_kg"].items():
        print(f"  {name:24s} {mass:.3f}")
    print(f"total mass: {info['total_mass_kg']:.3f} kg")
    x, y, z = info["com_crouched_m"]
    print(f"crouched stance: CoM ({x:+.4f}, {y:+.4f}, {z:.4f}) m, torso at "
          f"{info['torso_height_crouched_m']:.4f} m, CoM margin to the support polygon "
          f"{info['com_margin_crouched_m'] * 1000:.1f} mm")
    print("support polygon [m]: " + ", ".join(f"({px:+.3f}, {py:+.3f})"
                                                for px, py in info["support_polygon_m"]))
    return 0
