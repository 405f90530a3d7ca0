"""Regenerate the README's plan figure with the package's own code.

    .venv/bin/python bench/docs_figures.py [OUT_DIR]

writes ``OUT_DIR/plan_circular.png`` (default ``docs``): the 3D view of the demo's walk, 25
heuristic steps over random rough ground on a circular path (seed 0), 1350 px wide.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain
    from psp_opt.viz.plan_style import save_figure
    from psp_opt.viz.terrain_3d import plot_terrain_3d

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default="docs", type=Path)
    args = ap.parse_args(argv)
    plan = plan_walk(make_terrain("circular", 25, 0), 25)
    path = save_figure(
        plot_terrain_3d(plan, elev=38.0, azim=-60.0), args.out_dir / "plan_circular.png"
    )
    print(f"plot -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
