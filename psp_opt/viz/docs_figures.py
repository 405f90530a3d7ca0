"""Regenerate the README's plan figure with the package's own code.

``python -m psp_opt.viz.docs_figures [OUT_DIR]`` (default ``docs``) writes
``plan_circular.png``: the 3D view of the demo's walk, 25 heuristic steps over random rough
ground on a circular path (seed 0), 1350 px wide.
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain
    from psp_opt.viz.plan_style import save_figure
    from psp_opt.viz.terrain_3d import plot_terrain_3d

    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0] if args else "docs")
    plan = plan_walk(make_terrain("circular", 25, 0), 25)
    path = save_figure(plot_terrain_3d(plan, elev=38.0, azim=-60.0), out / "plan_circular.png")
    print(f"plot -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
