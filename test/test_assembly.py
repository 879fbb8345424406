"""The controller node's parameters as one config (cvmpc_ros.control.assembly), what they build
and the node's --help and start-up line, without a graph."""

from __future__ import annotations

import dataclasses
import math

import pytest

from cvmpc_ros.control.assembly import ControllerNodeConfig, assemble, describe, parameter_rows, parameters_help
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.nodes.controller_help import help_text


def test_every_field_is_a_declared_documented_parameter() -> None:
    rows = parameter_rows()
    names = [r[0] for r in rows]
    assert len(set(names)) == len(names)
    assert set(names) == {f.name for f in dataclasses.fields(ControllerNodeConfig)}
    text = parameters_help()
    for name, default, _ in rows:
        assert f"  {name} " in text, name
        assert type(default) in (str, bool, int, float), name  # a ROS parameter type
    assert "(default 'mpc-friction')" in text and "(default false)" in text
    full = help_text()  # the node's --help: its interfaces, the parameter lines filled in
    assert text in full and "{parameters}" not in full
    for word in ("/joint_states", "joint_command", "/diagnostics", "~/enable", "halted-limit"):
        assert word in full, word


@pytest.mark.parametrize(("field", "value"), [
    ("stamp", "later"), ("limit_fraction", 0.0), ("limit_fraction", 1.5), ("torch_threads", 0),
    ("stale_timeout", 0.0), ("receive_timeout", -1.0), ("rate", 0.0), ("table_clearance", -0.01),
    ("box_margin", -0.1), ("bounds_cost_weight", -1.0), ("step_budget", -0.001), ("step_budget", 1.5),
])
def test_bad_values_name_their_parameter(field: str, value: object) -> None:
    cfg = dataclasses.replace(ControllerNodeConfig(), **{field: value})
    with pytest.raises(ConfigError) as e:
        cfg.validate()
    assert e.value.field == field


def test_assemble_wires_bounds_into_loop_and_braking_tail() -> None:
    """What the parameters build, and the start-up line that says so."""
    cfg = ControllerNodeConfig(controller="mpc-goal", start_enabled=False, halt_disables=True, limit_fraction=0.5)
    built = assemble(cfg)
    assert built.bounds is not None and built.loop.bounds is built.bounds
    assert built.loop.planner.tail.bounds_excess is not None  # the tail keeps the same bounds
    assert built.loop.cfg.start_enabled is False and built.loop.cfg.halt_disables is True
    assert not built.loop.enabled and not built.model_ignored
    off_cfg = ControllerNodeConfig(controller="mpc-goal", motion_bounds=False, model="some/dir", sync=True)
    off = assemble(off_cfg)
    assert off.bounds is None and off.loop.planner.tail.bounds_excess is None and off.model_ignored
    commit = built.controller.spec.rolling.commit_periods
    assert describe(cfg, built) == (
        f"controller 'mpc-goal' believing 'cube', 50 Hz, step budget 16 ms, stamps 'robot', commit {commit} "
        f"periods, torch cpu x1; disabled until ~/enable true, limits x0.5, halt disables, motion bounds on "
        f"(table z 0 m + 0.02 m)")
    assert built.loop.planner.step_budget == 0.016
    # sync, or a zero budget: every iteration, as cvmpc eval
    assert off.loop.planner.step_budget == math.inf
    assert assemble(dataclasses.replace(cfg, step_budget=0.0)).loop.planner.step_budget == math.inf
    assert describe(dataclasses.replace(off_cfg, mu=0.4, stamp="zero"), off) == (
        f"controller 'mpc-goal' believing 'cube' mu 0.4, sync (a message per joint state), stamps 'zero', "
        f"commit {commit} periods, torch cpu x1; enabled, limits x1, halt waits for a new goal, motion bounds off")
    with pytest.raises(ConfigError, match="does not match"):
        assemble(ControllerNodeConfig(controller="mpc-goal", rate=40.0))


def test_params_files_load_as_the_node_config(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The shipped params files give the configs the node runs (what `cvmpc eval` takes its motion
    bounds from); a key the node does not declare is an error naming it."""
    sim = ControllerNodeConfig.from_params_file()
    real = ControllerNodeConfig.from_params_file("config/controller_real.yaml")
    assert sim.motion_bounds and sim.start_enabled and sim.bounds_cost_weight == real.bounds_cost_weight == 1e5
    assert (real.start_enabled, real.halt_disables, real.limit_fraction) == (False, True, 0.5)
    assert real.table_clearance == 0.05 and real.box_margin == 0.02
    assert sim.step_budget == real.step_budget == 0.016 and not sim.sync and not real.sync  # both real time
    bad = tmp_path / "c.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    table_hieght: 0.7\n")
    with pytest.raises(ConfigError) as e:
        ControllerNodeConfig.from_params_file(bad)
    assert e.value.field == "controller.ros__parameters.table_hieght"


def test_the_evaluation_runs_the_node_s_controller_with_its_bounds_cost() -> None:
    """`cvmpc eval` (its worker) and the node build the same cost terms from config/controller.yaml:
    the bounds priced on the rollouts (``motion_bounds``, its weight) where the node has bounds, and
    neither without them (``--no-motion-bounds``, ``motion_bounds: false``)."""
    from cvmpc_ros.evaluation import runner

    node = assemble(ControllerNodeConfig(controller="mpc-goal"))
    runner._init_worker(runner.EvalConfig(controller="mpc-goal", object="cube"), 1)
    names = [c.name for c in runner._WORKER["ctrl"].rollout.costs]  # type: ignore[attr-defined]
    assert names == [c.name for c in node.controller.rollout.costs] and names[-1] == "motion_bounds"
    assert runner._WORKER["ctrl"].rollout.costs[-1].weight == 1e5  # type: ignore[attr-defined]
    runner._init_worker(runner.EvalConfig(controller="mpc-goal", object="cube", motion_bounds=False), 1)
    off = assemble(ControllerNodeConfig(controller="mpc-goal", motion_bounds=False))
    names = [c.name for c in runner._WORKER["ctrl"].rollout.costs]  # type: ignore[attr-defined]
    assert names == [c.name for c in off.controller.rollout.costs] and "motion_bounds" not in names
