"""Reference runs of the rigid plant (Prototypes 1-3), recorded bit for bit, and how they were made.

``plant_reference.json`` holds, per prototype, the slider states and the pose
after every 10th of 300 steps of 1 ms under a PD law towards a moving target (the
forces depend on the state, so any change of a result changes the rest). It
was recorded with the plant of commit 79242ce, the last one before the rig's
plant options (elastic transmission, ripple), by

    PYTHONPATH=DIR python tests/data/plant_reference.py --old

where DIR holds that commit's ``workbench/plant/{model,plant}.py`` as package
``workbench_plant_ref`` (see ``tests/test_rig.py``). Without ``--old`` the
script prints how far today's plant is from the file.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

FILE = Path(__file__).with_name("plant_reference.json")
STEPS = 300


def run(plant_cls, prototype) -> list[list[str]]:
    """300 PD-driven steps of 1 ms from a tilted pose; every 10th step q, dq and pose as float.hex strings."""
    plant = plant_cls(prototype)
    out = plant.reset(pose=(0.93, 0.05, -0.04))
    q0 = [float(x) for x in out.q]
    rows = []
    for k in range(STEPS):
        t = k * 1e-3
        q = [float(x) for x in out.q]
        dq = [float(x) for x in out.dq]
        target = [q0[i] + 0.01 * math.sin(2 * math.pi * 2.0 * t + i) for i in range(3)]
        tau = [140.0 + 2.0e5 * (target[i] - q[i]) - 2.0e4 * dq[i] for i in range(3)]
        out = plant.step(tau, 1e-3)
        if k % 10 == 9:  # every 10th step: small file, and any change propagates to the later states
            rows.append([float(x).hex() for x in (*out.q, *out.dq, *out.pose)])
    return rows


def main(argv: list[str]) -> int:
    from workbench.robot import load_prototype

    if "--old" in argv:
        from workbench_plant_ref.plant import Plant  # noqa: PLC0415 - the old plant, on PYTHONPATH
    else:
        from workbench.plant import Plant
    data = {str(n): run(Plant, load_prototype(n)) for n in (1, 2, 3)}
    if "--old" in argv:
        FILE.write_text(json.dumps({"commit": "79242ce", "steps": STEPS, "runs": data}) + "\n")
        print(f"wrote {FILE}")
        return 0
    ref = json.loads(FILE.read_text())["runs"]
    for n, rows in data.items():
        worst = max(abs(float.fromhex(a) - float.fromhex(b)) for r1, r2 in zip(rows, ref[n]) for a, b in zip(r1, r2))
        print(f"prototype {n}: largest difference from the reference {worst:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
