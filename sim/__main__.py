"""``python -m sim``: check and render scene files.

python -m sim check SCENE            validate a scene (name or path); exit 2 on a bad one
python -m sim render SCENE OUT.png   top view of the scene
python -m sim raster SCENE OUT.png   ground-truth occupancy at sonar height (white = occupied)
python -m sim list                   the built-in scenes
"""

from __future__ import annotations

import argparse
import sys

from sim.compiled import compile_scene
from sim.robot import p3dx
from sim.scene import SceneError, builtin_scenes, load_scene, resolve_scene_path


def _compiled(name: str):
    path = resolve_scene_path(name)
    return compile_scene(load_scene(path), p3dx(), str(path))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("check", help="validate a scene file")
    p.add_argument("scene", help="built-in scene name or path to a YAML scene")
    p = sub.add_parser("render", help="draw a top view to PNG")
    p.add_argument("scene")
    p.add_argument("out", help="PNG file to write")
    p.add_argument("--px-per-m", type=float, default=50.0, help="scale (default 50)")
    p = sub.add_parser("raster", help="ground-truth occupancy image at sonar height")
    p.add_argument("scene")
    p.add_argument("out", help="PNG file to write")
    p.add_argument("--resolution", type=float, default=0.05, help="cell size in m (default 0.05)")
    sub.add_parser("list", help="list the built-in scenes")
    args = parser.parse_args(argv)

    try:
        if args.cmd == "list":
            print("\n".join(builtin_scenes()))
            return 0
        scene = _compiled(args.scene)
        if args.cmd == "check":
            print(
                f"{scene.source}: ok ({len(scene.bodies)} bodies, {len(scene.sonar)} sonar "
                f"segments, {len(scene.blocking)} blocking segments, "
                f"{len(scene.scene.goals_f0)} goals, {len(scene.scene.waypoints_f0)} waypoints)"
            )
        elif args.cmd == "render":
            from sim.render import render_scene, save_png

            if not args.px_per_m > 0:
                raise SceneError(f"--px-per-m: must be > 0, got {args.px_per_m}")
            save_png(render_scene(scene, args.px_per_m, p3dx(), scene.start_pose), args.out)
            print(f"wrote {args.out}")
        elif args.cmd == "raster":
            from sim.render import rasterize, save_png

            if not args.resolution > 0:
                raise SceneError(f"--resolution: must be > 0, got {args.resolution}")
            grid = rasterize(scene, args.resolution)
            save_png((grid.data[::-1] * 255).astype("uint8"), args.out)
            print(f"wrote {args.out} ({grid.shape[1]} x {grid.shape[0]} cells)")
    except (SceneError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
