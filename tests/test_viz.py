"""Plan figures: structure and plotted data checked against independent computations."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.figure import Figure

from psp_opt.model.manifold import sigma_apex
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from psp_opt.viz import plan_plots as pp

N_STEPS = 12


@pytest.fixture(scope="module")
def plan():
    return plan_walk(make_terrain("circular", N_STEPS, 0), N_STEPS)


@pytest.fixture(scope="module")
def strip_plan():
    return plan_walk(make_terrain("inclined", 8, 3), 8)


def _by_gid(fig: Figure, gid: str):
    found = fig.findobj(lambda a: a.get_gid() == gid)
    assert len(found) == 1, f"{len(found)} artists with gid {gid!r}"
    return found[0]


def _frame(heading):
    return np.array([math.cos(heading), math.sin(heading)]), np.array(
        [-math.sin(heading), math.cos(heading)]
    )


def _check_png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000


def test_importing_viz_does_not_import_matplotlib():
    code = (
        "import sys, psp_opt, psp_opt.viz as v\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported eagerly'\n"
        "f = v.plot_plan_summary\n"
        "assert 'matplotlib' in sys.modules and callable(f)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_terrain_3d(plan, tmp_path):
    fig = pp.plot_terrain_3d(plan)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 1 and fig.axes[0].name == "3d"
    n_markers = 0
    for side in ("left", "right"):
        sc = _by_gid(fig, f"footholds-{side}")
        xs, ys, zs = (np.asarray(c) for c in sc._offsets3d)
        feet = np.array([s.foot_W for s in plan.steps if s.stance == side])
        np.testing.assert_allclose(np.c_[xs, ys, zs], feet)
        n_markers += len(xs)
    assert n_markers == len(plan.steps)
    tr = _by_gid(fig, "transitions")
    assert len(np.asarray(tr._offsets3d[0])) == len(plan.steps) - 1
    x, y, z = _by_gid(fig, "com-path").get_data_3d()
    np.testing.assert_allclose(np.c_[x, y, z], plan.samples.com_W)
    # one top face per block, four sides per block, coloured by the block's height
    tops = _by_gid(fig, "terrain-tops")
    assert len(tops.get_facecolor()) == len(plan.terrain.blocks)
    assert len(_by_gid(fig, "terrain-sides").get_facecolor()) == 4 * len(plan.terrain.blocks)
    heights = sorted(float(b.corners_W[:, 2].mean()) for b in plan.terrain.blocks)
    norm = pp._terrain_norm(plan)
    cmap = pp.colormaps[pp.TERRAIN_CMAP]

    def rows(c):  # the face order may change with the 3D depth sorting
        c = np.asarray(c)
        return c[np.lexsort(c.T[::-1])]

    np.testing.assert_allclose(rows(tops.get_facecolor()), rows(cmap(norm(heights))), atol=1e-6)
    _check_png(pp.save_figure(fig, tmp_path / "terrain3d.png"))


def test_top_view(plan, tmp_path):
    fig = pp.plot_top_view(plan)
    assert len(fig.axes) == 2  # map + height colour bar
    assert "height" in fig.axes[1].get_ylabel()
    total = 0
    for side in ("left", "right"):
        off = _by_gid(fig, f"footholds-{side}").get_offsets()
        feet = np.array([s.foot_W[:2] for s in plan.steps if s.stance == side])
        np.testing.assert_allclose(off, feet)
        total += len(off)
    assert total == len(plan.steps)
    assert len(_by_gid(fig, "transitions").get_offsets()) == len(plan.steps) - 1
    np.testing.assert_allclose(_by_gid(fig, "com-path").get_xydata(), plan.samples.com_W[:, :2])
    _check_png(pp.save_figure(fig, tmp_path / "top.png"))


def test_phase_portraits_data_is_the_local_frame_transform(plan, tmp_path):
    fig = pp.plot_phase_portraits(plan, isoline_step=5)
    assert len(fig.axes) == 3  # sagittal, lateral, step colour bar
    smp = plan.samples
    for k in (0, 3, 5, N_STEPS - 1):
        st = plan.steps[k]
        e, n = _frame(st.heading_rad)
        idx = [i for i, c in enumerate(smp.contacts) if k in c]
        rel = smp.com_W[idx, :2] - st.foot_W[:2]
        vel = smp.com_velocity_W[idx, :2]
        sag = _by_gid(fig, f"sagittal-step-{k}").get_xydata()
        lat = _by_gid(fig, f"lateral-step-{k}").get_xydata()
        np.testing.assert_allclose(sag, np.c_[rel @ e, vel @ e], atol=1e-12)
        np.testing.assert_allclose(lat, np.c_[rel @ n, vel @ n], atol=1e-12)
    # the sagittal apex of an interior step: s = 0 at the lowest speed, s' = apex velocity
    sag = _by_gid(fig, "sagittal-step-5").get_xydata()
    i = int(np.argmin(np.abs(sag[:, 0])))
    assert sag[i, 1] == pytest.approx(plan.steps[5].apex_velocity_mps, abs=0.02)
    for name in ("sagittal", "lateral"):
        assert len(fig.findobj(lambda a, nm=name: str(a.get_gid()).startswith(f"{nm}-step-"))) == (
            len(plan.steps)
        )
        pts = _by_gid(fig, f"{name}-transitions").get_offsets()
        assert len(pts) == 2 * (len(plan.steps) - 1)
    # the dashed sigma = 0 isoline lies on Eq. 12's manifold of step 5
    st = plan.steps[5]
    zero = [
        c
        for c in fig.axes[0].collections
        if hasattr(c, "levels") and list(c.levels) == [0.0] and c.get_paths()
    ]
    assert len(zero) == 1
    v = np.vstack([p.vertices for p in zero[0].get_paths() if len(p.vertices)])
    assert len(v) > 20
    sig = sigma_apex(v[:, 0], v[:, 1], 0.0, st.omega, st.apex_velocity_mps)
    scale = st.apex_velocity_mps**4 / st.omega**2
    assert np.max(np.abs(sig)) < 0.02 * scale
    _check_png(pp.save_figure(fig, tmp_path / "phase.png"))


def test_forces_and_friction_angle(plan, tmp_path):
    fig = pp.plot_forces(plan)
    assert len(fig.axes) == 3
    smp = plan.samples
    ang = {s: _by_gid(fig, f"friction-angle-{s}").get_ydata() for s in ("left", "right")}
    fz = {s: _by_gid(fig, f"force-{s}-vertical").get_ydata() for s in ("left", "right")}
    fs = {s: _by_gid(fig, f"force-{s}-sagittal").get_ydata() for s in ("left", "right")}
    dual = [i for i, c in enumerate(smp.contacts) if len(c) == 2]
    single = [i for i, c in enumerate(smp.contacts) if len(c) == 1]
    for i in [single[3], single[len(single) // 2], dual[2], dual[-5], len(smp) - 1]:
        seen = set()
        for k, f in zip(smp.contacts[i], smp.forces_W[i], strict=True):
            st = plan.steps[k]
            nrm = plan.terrain.blocks[st.block_index].normal_W
            fn = f @ nrm
            ft = np.linalg.norm(np.cross(f, nrm))
            assert ang[st.stance][i] == pytest.approx(math.degrees(math.atan(ft / fn)), abs=1e-9)
            e, _ = _frame(st.heading_rad)
            assert fs[st.stance][i] == pytest.approx(f[:2] @ e, abs=1e-9)
            assert fz[st.stance][i] == pytest.approx(f[2], abs=1e-9)
            seen.add(st.stance)
        for side in {"left", "right"} - seen:  # swinging leg: no data
            assert np.isnan(ang[side][i]) and np.isnan(fz[side][i])
    # legs' vertical forces carry the body: sum = m (g + z'')
    total = np.nan_to_num(fz["left"]) + np.nan_to_num(fz["right"])
    expect = plan.robot.mass_kg * (plan.robot.gravity_mps2 + smp.com_acceleration_W[:, 2])
    np.testing.assert_allclose(total, expect, rtol=1e-9, atol=1e-6)
    limit = _by_gid(fig, "friction-limit")
    assert np.allclose(limit.get_ydata(), 45.0)
    assert np.nanmax(np.r_[ang["left"], ang["right"]]) < 45.0
    _check_png(pp.save_figure(fig, tmp_path / "forces.png"))


def test_com_accelerations(plan, tmp_path):
    fig = pp.plot_com_accelerations(plan)
    assert len(fig.axes) == 2
    smp = plan.samples
    a_s = _by_gid(fig, "acc-sagittal").get_ydata()
    a_l = _by_gid(fig, "acc-lateral").get_ydata()
    assert len(a_s) == len(smp)
    # single support: projection on the stance step's heading
    for i in range(0, len(smp), 37):
        if len(smp.contacts[i]) != 1:
            continue
        e, n = _frame(plan.steps[smp.contacts[i][0]].heading_rad)
        a = smp.com_acceleration_W[i, :2]
        assert a_s[i] == pytest.approx(a @ e, abs=1e-12)
        assert a_l[i] == pytest.approx(a @ n, abs=1e-12)
    # the horizontal magnitude is preserved everywhere and the curves have no jumps
    np.testing.assert_allclose(
        np.hypot(a_s, a_l), np.linalg.norm(smp.com_acceleration_W[:, :2], axis=1)
    )
    assert np.max(np.abs(np.diff(a_l))) < 0.2
    _check_png(pp.save_figure(fig, tmp_path / "acc.png"))


def test_summary(plan, tmp_path):
    fig = pp.plot_plan_summary(plan)
    # 3D + top view (2) + phase (3) + forces (3) + accelerations (2)
    assert len(fig.axes) == 11
    title = fig.get_suptitle()
    assert "circular" in title and f"{N_STEPS} steps" in title
    assert f"{plan.duration_s:.2f} s" in title
    assert len(fig.findobj(lambda a: a.get_gid() == "footholds-left")) == 2
    _check_png(pp.save_figure(fig, tmp_path / "plan.png"))


def test_summary_strip_terrain_and_plan_without_modes(strip_plan, tmp_path):
    no_modes = replace(strip_plan, modes=())
    fig = pp.plot_plan_summary(no_modes, title="custom title")
    assert len(fig.axes) == 11
    assert fig.get_suptitle() == "custom title"
    # dual-support shading comes from the contacts when there are no modes
    n_dual = sum(1 for m in strip_plan.modes if m[0] == "dual")
    acc_ax = _by_gid(fig, "acc-sagittal").axes
    assert len(acc_ax.patches) == n_dual
    _check_png(pp.save_figure(fig, tmp_path / "strip.png"))


def test_draw_into_subfigure_returns_root(plan):
    root = Figure(figsize=(12, 8))
    sub = root.subfigures(1, 2)
    out = pp.plot_com_accelerations(plan, fig=sub[1])
    assert out is root and len(root.axes) == 2
