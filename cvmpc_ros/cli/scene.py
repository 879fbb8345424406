"""``cvmpc scene``: write the MuJoCo waiter scene (robot + tray + object) as a standalone MJCF."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.robot_option import add_robot_argument


def register(subparsers: Any) -> None:
    """Add the ``scene`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "scene",
        help="write the MuJoCo scene (robot, tray, object) as a standalone MJCF file",
        description=(
            "Compile the URDF of the robot profile (--robot; config/robots/) with MuJoCo, add the tray "
            "and the object, "
            "and write the scene as one MJCF file that mujoco.MjModel.from_xml_path loads "
            "(keyframe 'home': arm at the 'center' start, object resting on the level tray)."
        ),
    )
    p.add_argument("--object", default="cube", metavar="NAME_OR_PATH",
                   help="a shipped object name (config/objects/NAME.yaml) or a YAML path (default: cube)")
    p.add_argument("--out", default="scene.xml", metavar="PATH", help="output MJCF file (default: scene.xml)")
    p.add_argument("--mount", default="arm", choices=("arm", "slide"),
                   help="'arm': the robot holds the tray; 'slide': the tray on x/y/z slide joints, no robot")
    add_robot_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the scene for ``args.object`` and write it to ``args.out``."""
    from sim_bridge.scene import build_scene  # lazy: MuJoCo only when this subcommand runs

    scene = build_scene(args.object, args.robot, mount=args.mount)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scene.to_xml())
    m = scene.model
    print(f"wrote {out} (robot '{scene.panda.name}', object '{scene.object.name}', mount {scene.mount}: "
          f"{m.nbody} bodies, "
          f"{m.njnt} joints, {m.nu} actuators, timestep {m.opt.timestep} s, keyframe 'home')")
    return 0
