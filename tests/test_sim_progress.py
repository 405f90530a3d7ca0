"""A Drake run's progress in simulated seconds, and ``plan_steps`` filled by ``simulate_plan``.

The progress callback only watches: a run with it has the same samples, bit for bit, as a
run without it. A library call of ``simulate_plan`` labels the closing touchdown itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from psp_opt.sizes import SimulatedTimeBar


def test_simulated_time_bar_counts_simulated_seconds_and_prints_nothing_disabled(capsys):
    from tqdm import tqdm

    with SimulatedTimeBar("sim", enabled=True) as bar:
        for t in (0.2, 0.4, 0.6000000000000001, 1.2500000000000002):
            bar(t, 1.25)
            assert isinstance(bar._bar, tqdm)
            assert bar._bar.total == 1.25 and bar._bar.n == min(t, 1.25)
    assert bar._bar is None  # closed
    with SimulatedTimeBar("sim", enabled=False) as quiet:
        quiet(0.5, 1.0)
        assert not isinstance(quiet._bar, tqdm)
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def two_runs():
    """A 3-step flat plan run in Drake without and with a progress callback (calls kept)."""
    pytest.importorskip("pydrake")
    from psp_opt.planning import plan_walk
    from psp_opt.sim.plan_adapter import simulate_plan
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain("flat", 3, 0), 3)
    calls: list[tuple[float, float]] = []
    quiet = simulate_plan(plan)
    told = simulate_plan(plan, progress=lambda t, d: calls.append((t, d)))
    return plan, quiet, told, calls


def test_a_run_with_progress_has_the_same_samples_bit_for_bit(two_runs):
    _, quiet, told, _ = two_runs
    assert not quiet.fell and quiet.sim_seconds == told.sim_seconds
    for name in ("t_s", "com_W", "com_velocity_W", "torso_rpy", "wheel_speed_radps"):
        a, b = getattr(quiet, name), getattr(told, name)
        assert a.shape == b.shape and a.size > 0 and np.array_equal(a, b), name
    for foot in ("left", "right"):
        assert np.array_equal(quiet.contact_forces_W[foot], told.contact_forces_W[foot])
    a, b = quiet.to_dict(), told.to_dict()
    for d in (a, b):
        d.pop("wall_seconds")
    assert a == b


def test_progress_is_told_every_chunk_of_simulated_time_up_to_the_end(two_runs):
    from psp_opt.sim.simulate import PROGRESS_CHUNK_S

    _, _, told, calls = two_runs
    t = np.array([c[0] for c in calls])
    durations = {c[1] for c in calls}
    assert len(durations) == 1 and durations.pop() == pytest.approx(told.t_s[-1], abs=1e-9)
    assert t[-1] == pytest.approx(told.t_s[-1], abs=1e-9)
    gaps = np.diff(t)
    assert np.all(gaps[:-1] >= PROGRESS_CHUNK_S - 1e-9)  # the last call ends the run
    assert np.all(gaps <= PROGRESS_CHUNK_S + 0.01 + 1e-9)  # one log period late at most
    assert len(calls) == pytest.approx(told.t_s[-1] / PROGRESS_CHUNK_S, abs=1.5)


def test_simulate_plan_fills_plan_steps_and_labels_the_closing_touchdown(two_runs):
    plan, quiet, _, _ = two_runs
    n = len(plan.steps)
    assert quiet.plan_steps == n
    d = quiet.to_dict()
    assert d["plan_steps"] == n
    steps = [td["step"] for td in d["touchdowns"]]
    assert [td["closing"] for td in d["touchdowns"]] == [s >= n for s in steps]
    assert steps[-1] == n and quiet.closing_touchdown is not None
    assert [int(td.step) for td in quiet.plan_touchdowns] == list(range(1, n))


def test_the_demo_drake_stage_shows_simulated_seconds_beside_its_parts():
    from tqdm import tqdm

    import psp_opt.demo as demo

    with demo._Stage(4, "Drake", 2, progress=True) as stage:
        stage.part("simulate")
        stage.simulated(0.4, 2.0)
        sim_bar = stage.sim_bar._bar
        assert isinstance(sim_bar, tqdm) and sim_bar.total == 2.0 and sim_bar.n == 0.4
        assert sim_bar.desc.startswith("4/4 Drake")
        stage.done()  # the part ends: its simulated-time bar too
        assert stage.sim_bar._bar is None and stage.bar.n == 1
