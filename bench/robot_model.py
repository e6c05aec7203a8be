"""Benchmark of the robot model: microseconds per FK solve and per regressor evaluation.

Prints figures; asserts nothing. Run: ``python bench/robot_model.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from workbench.robot import load_prototype
from workbench.robot.codegen import regressor_program
from workbench.robot.sample import SampleModel
from workbench.robot.dynamics import mass_matrix, parameter_vector, regressor
from workbench.robot.kinematics import forward_kinematics, inverse_kinematics


def per_call_us(fn, n: int) -> float:
    """Best of five runs of ``n`` calls, in microseconds per call."""
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main() -> None:
    os.environ.setdefault("WORKBENCH_NATIVE", "1")  # native kernels on, as the command line has them
    proto = load_prototype(1)
    g = proto.geometry
    phi = parameter_vector(proto)
    path = inverse_kinematics(g, 0.9, np.linspace(0, 0.2, 1001), np.linspace(0, -0.15, 1001))
    q = path.q
    prev = forward_kinematics(g, q[0])
    dq, ddq = np.array([0.1, -0.2, 0.15]), np.array([1.0, 0.5, -2.0])

    state = {"k": 0, "prev": prev}

    def fk_warm():
        state["k"] = (state["k"] + 1) % 1000
        state["prev"] = forward_kinematics(g, q[state["k"]], guess=state["prev"])

    cfg = forward_kinematics(g, q[500])
    fk_us = per_call_us(fk_warm, 2000)
    w_us = per_call_us(lambda: regressor(g, q[500], dq, ddq, cfg), 2000)
    both_us = per_call_us(lambda: regressor(g, q[500], dq, ddq, forward_kinematics(g, q[500], guess=cfg)), 2000)
    m_us = per_call_us(lambda: mass_matrix(g, phi, q[500], cfg), 1000)
    n = 10000
    qb = np.repeat(q[:1000], 10, axis=0)
    t0 = time.perf_counter()
    cb = forward_kinematics(g, qb)
    regressor(g, qb, np.tile(dq, (n, 1)), np.tile(ddq, (n, 1)), cb)
    batch_us = (time.perf_counter() - t0) / n * 1e6
    print("robot model, plain numpy, one sample per call")
    print(f"  forward kinematics (warm start, 1 kHz path): {fk_us:8.1f} us")
    print(f"  regressor W(q, dq, ddq), FK given:           {w_us:8.1f} us")
    print(f"  FK solve + regressor:                        {both_us:8.1f} us   (target < 150 us)")
    print(f"  mass matrix M(q), FK given:                  {m_us:8.1f} us")
    print(f"  batched FK + W over {n} samples:          {batch_us:8.2f} us per sample")

    cols = [i for i in range(phi.size) if phi[i] != 0.0]
    sample = SampleModel(g, cols, phi[cols])
    path_q = [tuple(v) for v in q.tolist()]
    dqt, ddqt = tuple(dq), tuple(ddq)
    state["k"] = 0

    def fast_fk():
        state["k"] = (state["k"] + 1) % 1000
        sample.forward(path_q[state["k"]])

    def fast_both():
        state["k"] = (state["k"] + 1) % 1000
        sample.regressor(path_q[state["k"]], dqt, ddqt)

    def fast_tau():
        state["k"] = (state["k"] + 1) % 1000
        sample.forces(path_q[state["k"]], dqt, ddqt)

    print("generated straight-line Python (workbench.robot.codegen), one sample per call")
    print(f"  forward kinematics (warm start):             {per_call_us(fast_fk, 5000):8.1f} us")
    print(f"  FK solve + regressor W (3 x 79):             {per_call_us(fast_both, 5000):8.1f} us   (target < 150 us)")
    print(f"  FK solve + true model's forces W @ Phi:      {per_call_us(fast_tau, 5000):8.1f} us")
    count = regressor_program(g).count()
    print(f"  operations of W: {count.additions} +/-, {count.multiplications} x/div, {count.functions} sin/cos")


if __name__ == "__main__":
    main()
