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

from cvmpc_ros.cli.robot_option import add_robot_argument

BUDGET_MS = 20.0  #: [ms] one period of the 50 Hz control loop


def register(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: kinematics, physics, tracking, MPC step per controller",
        description=(
            "Measure on this machine: batched tray kinematics throughput (10,000 states) against "
            "Pinocchio's per-state loop; lockstep physics speed against real time; the emulated "
            "joint controller's tracking error; the value ensemble's pass in the CV-MPC step (GFLOP/s "
            "against this machine's float32 matmul, measured in the same run); and the median / p95 MPC "
            "step of each controller at its default N and H with its share of the 20 ms budget of a "
            "50 Hz loop (--stride / --chunk / --ensemble-threads override the value term's settings)."
        ),
    )
    p.add_argument("--json", type=Path, default=None, help="write every printed figure here")
    p.add_argument("--steps", type=int, default=100, help="MPC steps timed per controller")
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2: this machine's cores)")
    p.add_argument("--mpc-threads", type=int, default=1,
                   help="torch intra-op threads of the mpc_step and ensemble sections (default 1: as the controller "
                        "node runs, its torch_threads; the ensemble pass itself uses value_ensemble.threads workers)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--only", nargs="*", default=None,
                   choices=("kinematics", "physics", "tracking", "mpc_step", "optimizer", "ensemble"),
                   help="run only these sections")
    p.add_argument("--controllers", nargs="*", default=None, metavar="NAME",
                   help="mpc_step: only these controllers (default: all)")
    p.add_argument("--stride", type=int, default=None,
                   help="override value_ensemble.stride of the controllers with a value term (1: V at every "
                        "horizon step, as in the paper; default: each YAML's)")
    p.add_argument("--chunk", type=int, default=None, help="override value_ensemble.chunk (0: auto tiles)")
    p.add_argument("--ensemble-threads", type=int, default=None,
                   help="override value_ensemble.threads (0: as many as --mpc-threads)")
    add_robot_argument(p)
    p.set_defaults(func=run)


def controller_spec(name: str, stride: int | None = None, chunk: int | None = None,
                    threads: int | None = None) -> Any:
    """The spec of controller ``name`` with its value term's stride / chunk / threads overridden
    (those given; a controller without a value term is returned as it is)."""
    import dataclasses

    from cvmpc_ros.control.spec import load_controller_spec

    spec = load_controller_spec(name)
    kw: dict[str, Any] = {k: v for k, v in (("stride", stride), ("chunk", chunk), ("threads", threads))
                          if v is not None}
    if spec.value_ensemble is None or not kw:
        return spec
    return dataclasses.replace(spec, value_ensemble=dataclasses.replace(spec.value_ensemble, **kw))


def build_controller(spec: Any, obj: Any, device: str, panda: Any = None, robot: str = "panda") -> Any:
    """make_controller for a spec object (``controller_spec``), on ``panda`` or the profile ``robot``."""
    import torch

    from cvmpc_ros.control.controller import WaiterController
    from cvmpc_ros.control.factory import value_cost
    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.devices import check_device
    from cvmpc_ros.robot.model import build_robot_model

    dev = check_device(device)
    return WaiterController(spec, panda or build_robot_model(robot), obj, load_workspace(), device=dev,
                            dtype=torch.float32, extra_costs=value_cost(spec, dev, torch.float32))


class _TimedTerm:
    """A cost term that adds the wall time spent in it to ``seconds`` (bench only)."""

    def __init__(self, term: Any, sync: bool):
        self.term, self.sync, self.seconds = term, sync, 0.0
        self.name = term.name
        self.needs_jacobian = term.needs_jacobian

    def __call__(self, traj: Any) -> Any:
        import torch

        t0 = time.perf_counter()
        out = self.term(traj)
        if self.sync:
            torch.cuda.synchronize()
        self.seconds += time.perf_counter() - t0
        return out


class _TimedTail:
    """A braking tail that appends the wall time of each call [ms] to ``ms`` (bench only)."""

    def __init__(self, tail: Any):
        self.tail = tail
        self.ms: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.tail, name)

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        out = self.tail(*args)
        self.ms.append((time.perf_counter() - t0) * 1e3)
        return out


def bench_kinematics(device: str, batch: int = 10_000, repeats: int = 20, robot: str = "panda") -> dict[str, Any]:
    import torch

    from cvmpc_ros.robot.kinematics import TrayKinematics
    from cvmpc_ros.robot.model import build_robot_model

    panda = build_robot_model(robot)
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


def bench_mpc_steps(device: str, steps: int, names: list[str] | None = None, stride: int | None = None,
                    chunk: int | None = None, threads: int | None = None, robot: str = "panda") -> dict[str, Any]:
    """Median / p95 MPC step of each controller (``names``; default all), its whole period, the
    braking tail's calls in it (``tail_*_ms``: the planner's tail, without motion bounds), and for
    those with a value term the time inside that term (``value_ms``) and its stride."""
    import torch

    from cvmpc_ros.control.costs.value_ensemble import ValueEnsembleCost
    from cvmpc_ros.control.spec import controller_names
    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model

    obj = load_object("cube")
    panda = build_robot_model(robot)
    out: dict[str, Any] = {}
    for name in names or controller_names():
        spec = controller_spec(name, stride, chunk, threads)
        ctrl = build_controller(spec, obj, device, panda)
        costs = ctrl.rollout.costs
        timed = None
        for i, c in enumerate(costs):
            if isinstance(c, ValueEnsembleCost):
                timed = costs[i] = _TimedTerm(c, sync=device.startswith("cuda"))
        q = ctrl.panda.config.home_q("center")
        ctrl.reset(q)
        ctrl.set_goal(np.array([0.45, 0.3, 0.5]))
        planner = ctrl.planner()
        tail = planner.tail = _TimedTail(planner.tail)
        planner.reset(q, 1.0)
        ts, ticks, vals = [], [], []
        for k in range(1, steps + 11):
            if timed is not None:
                timed.seconds = 0.0
            if k == 11:
                tail.ms.clear()
            t0 = time.perf_counter()
            plan = planner.plan(k, step=True)  # the whole period: the MPC step, its plan, the braking tail
            tick = (time.perf_counter() - t0) * 1e3
            if k > 10:
                assert plan.step is not None
                ts.append(plan.step.step_ms)
                ticks.append(tick)
                vals.append(0.0 if timed is None else timed.seconds * 1e3)
        r = {"median_ms": float(np.median(ts)), "p95_ms": float(np.percentile(ts, 95)),
             "tick_median_ms": float(np.median(ticks)), "tick_p95_ms": float(np.percentile(ticks, 95)),
             "N": ctrl.spec.mppi.num_particles, "H": ctrl.spec.mppi.horizon, "device": device,
             "budget_share": float(np.median(ticks)) / BUDGET_MS, "threads": torch.get_num_threads(),
             "tail_median_ms": float(np.median(tail.ms)) if tail.ms else 0.0,
             "tail_p95_ms": float(np.percentile(tail.ms, 95)) if tail.ms else 0.0}
        if timed is not None:
            ve = spec.value_ensemble
            r.update(value_ms=float(np.median(vals)), stride=ve.stride, chunk=ve.chunk,
                     ensemble_threads=timed.term.workers)
        out[name] = r
    return out


def _median_seconds(f: Any, repeats: int, warmup: int = 2, sync: bool = False) -> tuple[float, float]:
    """Median wall time and median process CPU time (all threads) of ``f()``, in seconds. On a
    machine shared with other processes the wall time grows, the CPU time much less."""
    import torch

    for _ in range(warmup):
        f()
    wall, cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        f()
        if sync:
            torch.cuda.synchronize()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def bench_matmul(n: int = 2048, repeats: int = 10, device: str = "cpu") -> dict[str, Any]:
    """This machine's float32 GEMM throughput (the roofline the ensemble is compared with)."""
    import torch

    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    sec, cpu = _median_seconds(lambda: a @ b, repeats, sync=device.startswith("cuda"))
    return {"n": n, "ms": sec * 1e3, "gflops": 2 * n**3 / sec / 1e9, "cpu_ms": cpu * 1e3,
            "gflops_per_cpu_s": 2 * n**3 / max(cpu, 1e-9) / 1e9, "threads": torch.get_num_threads()}


def bench_layer_matmuls(K: int, sizes: list[int], states: int, repeats: int = 10,
                        device: str = "cpu") -> dict[str, Any]:
    """The float32 GEMMs of a K-member ensemble with layer sizes ``sizes`` (D, h_1, ..., 1) on
    ``states`` states, each layer one torch call over all members and all states (layer 0 one
    ``mm``, the others one ``bmm``), no bias or activation: the matmul rate at the ensemble's
    shapes, as a plain batched forward would run them."""
    import torch

    x = torch.randn(sizes[0], states, device=device)
    w0 = torch.randn(K * sizes[1], sizes[0], device=device)
    hs = [torch.randn(K, sizes[i], states, device=device) for i in range(1, len(sizes) - 1)]
    ws = [torch.randn(K, sizes[i + 1], sizes[i], device=device) for i in range(1, len(sizes) - 1)]

    def layers() -> None:
        torch.mm(w0, x)
        for w, h in zip(ws, hs, strict=True):
            torch.bmm(w, h)

    sec, _ = _median_seconds(layers, repeats, sync=device.startswith("cuda"))
    flops = 2 * K * states * sum(sizes[i] * sizes[i + 1] for i in range(len(sizes) - 1))
    return {"K": K, "sizes": sizes, "states": states, "ms": sec * 1e3, "gflops": flops / sec / 1e9}


def bench_ensemble(device: str, repeats: int = 30, stride: int | None = None, chunk: int | None = None,
                   threads: int | None = None, controller: str = "cvmpc", seed: int = 0,
                   robot: str = "panda") -> dict[str, Any]:
    """The value term of ``controller`` on one rollout of its own (N particles x H steps of random
    accelerations from the home pose), exactly as the MPC step calls it.

    ``states`` is the number of observations the term actually evaluated (N x the queried steps);
    ``flops`` = ``flops_per_state`` x ``states`` (all used members, all layers, 2 per multiply-add);
    ``ms`` / ``gflops``: the ensemble pass (``ValueEnsembleCost.ensemble_pass``), median wall time;
    ``cpu_ms`` / ``gflops_per_cpu_s``: the same per CPU-second of this process (less sensitive to
    other processes on the machine); ``gather_ms``: building its observation columns;
    ``term_ms``: the whole term (gather, pass, pessimism).
    """
    import torch

    from cvmpc_ros.control.costs.value_ensemble import ValueEnsembleCost
    from cvmpc_ros.control.rollout import RolloutState
    from cvmpc_ros.objects import load_object

    spec = controller_spec(controller, stride, chunk, threads)
    ctrl = build_controller(spec, load_object("cube"), device, robot=robot)
    term = next(c for c in ctrl.rollout.costs if isinstance(c, ValueEnsembleCost))
    N, H = spec.mppi.num_particles, spec.mppi.horizon
    dev, dt = ctrl.device, ctrl.dtype
    q0 = torch.as_tensor(ctrl.panda.config.home_q("center"), dtype=dt, device=dev)
    st = RolloutState(q=q0, dq=torch.zeros_like(q0), goal=torch.tensor([0.45, 0.3, 0.5], dtype=dt, device=dev))
    g = torch.Generator().manual_seed(seed)
    acts = (0.5 * torch.randn(N, H, q0.shape[0], generator=g, dtype=dt)).to(dev)
    traj = ctrl.rollout.trajectory(st, acts)
    cols = term.columns(traj)
    states = int(cols[0].numel())
    sync = device.startswith("cuda")
    sec, cpu = _median_seconds(lambda: term.ensemble_pass(cols), repeats, warmup=3, sync=sync)
    gather, _ = _median_seconds(lambda: term.columns(traj), repeats, sync=sync)
    whole, _ = _median_seconds(lambda: term(traj), repeats, sync=sync)
    m = term.model
    flops = m.flops_per_state(term.K) * states
    ve = spec.value_ensemble
    return {"controller": controller, "K": term.K, "hidden": list(m.hidden), "obs_set": m.obs_set, "N": N, "H": H,
            "stride": ve.stride, "states": states, "chunk": ve.chunk, "workers": term.workers,
            "flops": flops, "ms": sec * 1e3, "gflops": flops / sec / 1e9, "cpu_ms": cpu * 1e3,
            "gflops_per_cpu_s": flops / max(cpu, 1e-9) / 1e9, "gather_ms": gather * 1e3,
            "term_ms": whole * 1e3, "device": device, "sizes": [m.D, *m.hidden, 1]}


def run(args: argparse.Namespace) -> int:
    import torch

    from cvmpc_ros.devices import check_device

    check_device(args.device)
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as the controller node does
    want = set(args.only or ("kinematics", "physics", "tracking", "mpc_step", "optimizer", "ensemble"))
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    res: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                       "torch": torch.__version__, "threads": args.threads, "load_1min": load1}}
    if load1 > 0.5:
        print(f"note        1-min load average {load1:.1f} before the run: other processes share the CPUs and "
              f"inflate wall times (compare the ratios, which are measured in the same run)")
    if "kinematics" in want:
        k = bench_kinematics(args.device, robot=args.robot)
        res["kinematics"] = k
        print(f"kinematics  batch {k['batch']}: float32 {k['float32']['ms']:.1f} ms "
              f"({k['float32']['states_per_s'] / 1e6:.2f} M states/s), float64 {k['float64']['ms']:.1f} ms; "
              f"Pinocchio loop {k['pinocchio_loop']['us_per_state']:.1f} us/state -> "
              f"batched float32 is {k['speedup_float32_vs_pinocchio_loop']:.0f}x")
    if "physics" in want:
        from sim_bridge.bench import bench_physics

        ph = bench_physics(robot=args.robot)
        res["physics"] = ph
        print("physics     " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in ph.items()))
    if "tracking" in want:
        from sim_bridge.bench import tracking_report

        tr = tracking_report(robot=args.robot)
        res["tracking"] = tr
        print("tracking    " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                         for k, v in tr.items()))
    if "optimizer" in want:
        from cvmpc_ros.mpc.bench import bench_optimizer_overhead

        ob = bench_optimizer_overhead(N=200, H=20, nu=7, device=args.device)
        res["optimizer"] = ob
        print(f"optimizer   overhead (N 200, H 20, trivial cost) {ob['overhead_ms']:.2f} ms / step")
    over = {"stride": args.stride, "chunk": args.chunk, "threads": args.ensemble_threads}
    if "ensemble" in want:
        torch.set_num_threads(args.mpc_threads)  # the term as the node runs it (its pass: value_ensemble.threads)
        en = bench_ensemble(args.device, **over, robot=args.robot)
        torch.set_num_threads(args.threads)
        mm = bench_matmul(device=args.device)
        lm = bench_layer_matmuls(en["K"], en["sizes"], en["states"], device=args.device)
        en["matmul_gflops"] = mm["gflops"]
        en["share_of_matmul"] = en["gflops"] / mm["gflops"]
        en["layer_matmul_gflops"] = lm["gflops"]
        en["share_of_layer_matmul"] = en["gflops"] / lm["gflops"]
        en["cpu_share_of_matmul"] = en["gflops_per_cpu_s"] / mm["gflops_per_cpu_s"]
        res["matmul"] = mm
        res["layer_matmul"] = lm
        res["ensemble"] = en
        print(f"matmul      float32 {mm['n']}x{mm['n']} on {mm['threads']} threads: {mm['gflops']:.0f} GFLOP/s; "
              f"the ensemble's layers as plain GEMMs over all {lm['states']} states (one mm / bmm per layer, "
              f"sizes {lm['sizes']} x K {lm['K']}): {lm['gflops']:.0f} GFLOP/s")
        print(f"ensemble    {en['controller']}: K {en['K']} {en['hidden']} on {en['states']} '{en['obs_set']}' "
              f"states (N {en['N']} x {-(-en['H'] // en['stride'])} of H {en['H']} steps, stride {en['stride']}; "
              f"chunk {en['chunk']}, {en['workers']} worker(s)): {en['flops'] / 1e6:.0f} MFLOP in {en['ms']:.2f} ms = "
              f"{en['gflops']:.1f} GFLOP/s = {100 * en['share_of_matmul']:.0f} % of the {mm['n']}x{mm['n']} matmul, "
              f"{100 * en['share_of_layer_matmul']:.0f} % of the layer GEMMs; the whole term "
              f"{en['term_ms']:.2f} ms (gather {en['gather_ms']:.2f} ms); per CPU-second "
              f"{en['gflops_per_cpu_s']:.0f} vs the matmul's {mm['gflops_per_cpu_s']:.0f} GFLOP/s = "
              f"{100 * en['cpu_share_of_matmul']:.0f} %")
    if "mpc_step" in want:
        torch.set_num_threads(args.mpc_threads)
        ms = bench_mpc_steps(args.device, args.steps, args.controllers, **over, robot=args.robot)
        torch.set_num_threads(args.threads)
        res["mpc_step"] = ms
        for name, m in ms.items():
            val = (f"  value term {m['value_ms']:5.1f} ms (stride {m['stride']}, chunk {m['chunk']}, "
                   f"{m['ensemble_threads']} worker(s))" if "value_ms" in m else "")
            print(f"mpc_step    {name:<16} median {m['median_ms']:5.1f} ms  p95 {m['p95_ms']:5.1f} ms  "
                  f"whole period (step + plan + tail) median {m['tick_median_ms']:5.1f} ms  p95 "
                  f"{m['tick_p95_ms']:5.1f} ms  braking tail median {m['tail_median_ms']:4.2f} ms  p95 "
                  f"{m['tail_p95_ms']:4.2f} ms  N {m['N']} H {m['H']} {m['device']} {m['threads']} thread(s)  = "
                  f"{100 * m['budget_share']:.0f} % of the 20 ms budget{val}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {args.json}")
    return 0
