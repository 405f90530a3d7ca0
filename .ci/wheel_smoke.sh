#!/usr/bin/env bash
# Wheel smoke test: build the wheel, install it non-editable in a fresh venv (its
# dependencies taken from .venv through a path entry, so nothing is downloaded), and run
# psp plan, simulate and demo from an empty folder, checking the wheel's copy is the one used.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$root/.venv/bin/pip" wheel -q --no-deps -w "$work/dist" "$root"
python3.11 -m venv "$work/venv"
deps="$("$root/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
own="$("$work/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$deps" > "$own/_psp_smoke_deps.pth"
"$work/venv/bin/pip" install -q --no-deps --no-index "$work"/dist/psp_opt-*.whl
cd "$work"
"$work/venv/bin/python" -c '
import pathlib, sys, psp_opt
where = pathlib.Path(psp_opt.__file__).resolve()
sys.exit(0 if "site-packages" in where.parts else f"psp_opt imported from {where}, not the wheel")'
"$work/venv/bin/psp" plan --terrain convex --steps 6 --seed 1 --out plan.json
"$work/venv/bin/psp" simulate --terrain flat --steps 3 --out sim.json
"$work/venv/bin/psp" demo --out-dir demo
test -s demo/sim.html && test -s demo/plan_optimized.json
echo "wheel smoke test passed"
