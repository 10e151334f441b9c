"""franka-sim's own dynamics at given joint angles: the MJCF plant franka-sim
runs (built by fr3_mjcf.py), loaded in MuJoCo, with the arm at rest.

Usage: fr3_plant_dynamics.py MODEL.xml Q.json   (the franka-sim venv's python)
Q.json holds a list of 7-vectors. Prints one JSON object: for each q, the
gravity torques (MuJoCo's bias force at zero velocity) and the joint-space
mass matrix without the joints' armature (which only the plant has: it
stands for the motors' rotor inertia).
"""
import json
import sys

import mujoco
import numpy as np


def main() -> int:
    if len(sys.argv) != 3:
        print("usage: fr3_plant_dynamics.py MODEL.xml Q.json", file=sys.stderr)
        return 2
    model = mujoco.MjModel.from_xml_path(sys.argv[1])
    data = mujoco.MjData(model)
    assert model.nv == 7, model.nv
    out = []
    for q in json.load(open(sys.argv[2])):
        data.qpos[:] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        m = np.zeros((7, 7))
        mujoco.mj_fullM(model, m, data.qM)
        m -= np.diag(model.dof_armature)
        out.append({"gravity": data.qfrc_bias.tolist(), "mass_matrix": m.tolist()})
    print(json.dumps({"mujoco": mujoco.__version__, "gravity_m_s2": model.opt.gravity.tolist(), "cases": out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
