"""``cvmpc bench``: speed figures, each measured in this run (ratios from the same run)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

BUDGET_MS = 20.0  #: [ms] one period of the 50 Hz control loop


def register(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: kinematics, physics, tracking, MPC step per controller",
        description=(
            "Measure on this machine: batched tray kinematics throughput (10,000 states) against "
            "Pinocchio's per-state loop; lockstep physics speed against real time; the emulated "
            "joint controller's tracking error; and the median / p95 MPC step of each controller "
            "at its default N and H with its share of the 20 ms budget of a 50 Hz loop."
        ),
    )
    p.add_argument("--json", type=Path, default=None, help="write every printed figure here")
    p.add_argument("--steps", type=int, default=100, help="MPC steps timed per controller")
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2: this machine's cores)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--only", nargs="*", default=None,
                   choices=("kinematics", "physics", "tracking", "mpc_step", "optimizer", "ensemble"),
                   help="run only these sections")
    p.set_defaults(func=run)


def bench_kinematics(device: str, batch: int = 10_000, repeats: int = 20) -> dict[str, Any]:
    import torch

    from cvmpc_ros.robot.kinematics import TrayKinematics
    from cvmpc_ros.robot.model import build_panda_model

    panda = build_panda_model()
    rng = np.random.default_rng(0)
    q = rng.uniform(panda.q_lower, panda.q_upper, (batch, 7))
    dq = rng.uniform(-2, 2, (batch, 7))
    ddq = rng.uniform(-10, 10, (batch, 7))
    out: dict[str, Any] = {"batch": batch, "device": device}
    for name, dt in (("float32", torch.float32), ("float64", torch.float64)):
        kin = TrayKinematics(panda, dtype=dt, device=device)
        Q, DQ, DDQ = (torch.tensor(x, dtype=dt, device=device) for x in (q, dq, ddq))
        for _ in range(3):
            kin(Q, DQ, DDQ)
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            kin(Q, DQ, DDQ)
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            ts.append(time.perf_counter() - t0)
        med = float(np.median(ts))
        out[name] = {"ms": med * 1e3, "states_per_s": batch / med}
    n_pin = 2000
    t0 = time.perf_counter()
    for b in range(n_pin):
        panda.tray_state(q[b], dq[b], ddq[b])
    per = (time.perf_counter() - t0) / n_pin
    out["pinocchio_loop"] = {"us_per_state": per * 1e6, "states_per_s": 1.0 / per,
                             "note": "Python loop over pin.forwardKinematics + frame velocity/acceleration/Jacobian"}
    out["speedup_float32_vs_pinocchio_loop"] = out["float32"]["states_per_s"] / out["pinocchio_loop"]["states_per_s"]
    return out


def bench_mpc_steps(device: str, steps: int) -> dict[str, Any]:
    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.control.spec import controller_names
    from cvmpc_ros.objects import load_object

    obj = load_object("cube")
    out: dict[str, Any] = {}
    for name in controller_names():
        ctrl = make_controller(name, obj, device=device)
        q = ctrl.panda.config.home_q("center")
        ctrl.reset(q)
        ctrl.set_goal(np.array([0.45, 0.3, 0.5]))
        planner = ctrl.planner()
        planner.reset(q, 1.0)
        ts, ticks = [], []
        for k in range(1, steps + 11):
            t0 = time.perf_counter()
            plan = planner.plan(k, step=True)  # the whole period: the MPC step, its plan, the braking tail
            tick = (time.perf_counter() - t0) * 1e3
            if k > 10:
                assert plan.step is not None
                ts.append(plan.step.step_ms)
                ticks.append(tick)
        out[name] = {"median_ms": float(np.median(ts)), "p95_ms": float(np.percentile(ts, 95)),
                     "tick_median_ms": float(np.median(ticks)), "tick_p95_ms": float(np.percentile(ticks, 95)),
                     "N": ctrl.spec.mppi.num_particles, "H": ctrl.spec.mppi.horizon, "device": device,
                     "budget_share": float(np.median(ticks)) / BUDGET_MS, "threads": torch.get_num_threads()}
    return out


def bench_matmul(n: int = 2048, repeats: int = 10) -> dict[str, Any]:
    """This machine's float32 GEMM throughput (the roofline the ensemble is compared with)."""
    import torch

    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(2):
        a @ b
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        ts.append(time.perf_counter() - t0)
    sec = float(np.median(ts))
    return {"n": n, "ms": sec * 1e3, "gflops": 2 * n**3 / sec / 1e9}


def bench_ensemble(device: str, repeats: int = 30) -> dict[str, Any]:
    """The shipped value ensemble over as many states as the 'cvmpc' controller queries per step."""
    import torch

    from cvmpc_ros.control.factory import resolve_model
    from cvmpc_ros.control.spec import load_controller_spec
    from cvmpc_ros.learning.model_io import load_model
    from cvmpc_ros.learning.observations import obs_dim

    spec = load_controller_spec("cvmpc")
    ve = spec.value_ensemble
    assert ve is not None
    loaded = load_model(resolve_model(ve.model, ve.kind), device=device)
    m = loaded.model
    n_states = spec.mppi.num_particles * len(range(0, spec.mppi.horizon, ve.stride))
    x = torch.randn(n_states, obs_dim(loaded.obs_set), device=device)
    for _ in range(3):
        m.evaluate(x, chunk=ve.chunk)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.evaluate(x, chunk=ve.chunk)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        ts.append(time.perf_counter() - t0)
    sec = float(np.median(ts))
    return {"K": m.K, "hidden": list(m.hidden), "obs_set": loaded.obs_set, "states": n_states, "chunk": ve.chunk,
            "ms": sec * 1e3, "gflops": m.flops_per_state() * n_states / sec / 1e9, "device": device}


def run(args: argparse.Namespace) -> int:
    import torch

    from cvmpc_ros.devices import check_device

    check_device(args.device)
    torch.set_num_threads(args.threads)
    want = set(args.only or ("kinematics", "physics", "tracking", "mpc_step", "optimizer", "ensemble"))
    res: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                       "torch": torch.__version__, "threads": args.threads}}
    if "kinematics" in want:
        k = bench_kinematics(args.device)
        res["kinematics"] = k
        print(f"kinematics  batch {k['batch']}: float32 {k['float32']['ms']:.1f} ms "
              f"({k['float32']['states_per_s'] / 1e6:.2f} M states/s), float64 {k['float64']['ms']:.1f} ms; "
              f"Pinocchio loop {k['pinocchio_loop']['us_per_state']:.1f} us/state -> "
              f"batched float32 is {k['speedup_float32_vs_pinocchio_loop']:.0f}x")
    if "physics" in want:
        from sim_bridge.bench import bench_physics

        ph = bench_physics()
        res["physics"] = ph
        print("physics     " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in ph.items()))
    if "tracking" in want:
        from sim_bridge.bench import tracking_report

        tr = tracking_report()
        res["tracking"] = tr
        print("tracking    " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in tr.items()))
    if "optimizer" in want:
        from cvmpc_ros.mpc.bench import bench_optimizer_overhead

        ob = bench_optimizer_overhead(N=200, H=20, nu=7, device=args.device)
        res["optimizer"] = ob
        print(f"optimizer   overhead (N 200, H 20, trivial cost) {ob['overhead_ms']:.2f} ms / step")
    if "ensemble" in want:
        mm = bench_matmul()
        en = bench_ensemble(args.device)
        en["matmul_gflops"] = mm["gflops"]
        en["share_of_matmul"] = en["gflops"] / mm["gflops"]
        res["matmul"] = mm
        res["ensemble"] = en
        print(f"matmul      float32 {mm['n']}x{mm['n']}: {mm['gflops']:.0f} GFLOP/s")
        print(f"ensemble    K {en['K']} {en['hidden']} on {en['states']} '{en['obs_set']}' states (chunks of "
              f"{en['chunk']}): {en['ms']:.1f} ms = {en['gflops']:.1f} GFLOP/s, {100 * en['share_of_matmul']:.0f} % "
              f"of this machine's matmul")
    if "mpc_step" in want:
        ms = bench_mpc_steps(args.device, args.steps)
        res["mpc_step"] = ms
        for name, m in ms.items():
            print(f"mpc_step    {name:<16} median {m['median_ms']:5.1f} ms  p95 {m['p95_ms']:5.1f} ms  "
                  f"whole period (step + plan + tail) median {m['tick_median_ms']:5.1f} ms  p95 "
                  f"{m['tick_p95_ms']:5.1f} ms  N {m['N']} H {m['H']} {m['device']}  = "
                  f"{100 * m['budget_share']:.0f} % of the 20 ms budget")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {args.json}")
    return 0
