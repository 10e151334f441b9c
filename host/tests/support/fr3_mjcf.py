"""Build franka-sim's FR3 MJCF offline from the URDF the franka-sim package ships.

franka-sim's MuJoCo backend loads the Menagerie FR3 model through
`robot_descriptions`, which downloads it on first use. Without a network this
builds an equivalent model from `franka_sim/models/fr3.urdf`: every visual and
collision element is dropped (the URDF names meshes that the package does not
ship), so the arm has inertias and joints but no geometry, and franka-sim's
self-collision check finds no link pairs to watch (it is off). MuJoCo's URDF
import keeps joint ranges and friction from `<limit>`/`<dynamics>`; armature
and damping are Menagerie's FR3 model's (below).

Usage: fr3_mjcf.py OUT.xml   (run with the franka-sim venv's python)
"""
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import franka_sim


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: fr3_mjcf.py OUT.xml", file=sys.stderr)
        return 2
    out = Path(sys.argv[1])
    urdf = Path(franka_sim.__file__).parent / "models" / "fr3.urdf"
    tree = ET.parse(urdf)
    root = tree.getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    # Keep the fixed-joint bodies (link8, the flange) instead of fusing them.
    mujoco_ext = ET.SubElement(root, "mujoco")
    ET.SubElement(mujoco_ext, "compiler", {"fusestatic": "false", "discardvisual": "true"})
    stripped = out.with_suffix(".urdf")
    out.parent.mkdir(parents=True, exist_ok=True)
    tree.write(stripped)
    spec = mujoco.MjSpec.from_file(str(stripped))
    # The URDF's joints carry no rotor inertia: link 7's own inertia about
    # its axis is 5.6e-7 kg·m², so the smallest torque spins it. MuJoCo
    # Menagerie's franka_fr3/fr3.xml gives joints 1-4 armature 0.195 kg·m²,
    # joints 5-7 0.074, and every joint damping 0.21 N·m·s/rad; so does this
    # model (the URDF's friction stays). The URDF's joint ranges are limits.
    for joint in spec.joints:
        joint.armature = 0.195 if joint.name in ("joint1", "joint2", "joint3", "joint4") else 0.074
        joint.damping = 0.21
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.compile()
    out.write_text(spec.to_xml())
    joints = [j.name for j in spec.joints]
    print(f"wrote {out}: {len(joints)} joints {joints}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
