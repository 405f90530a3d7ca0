"""Campaign configs: validation (one-line errors, exit 2) and seeded trial draws."""

import copy

import numpy as np
import pytest

from psp_opt.campaign.config import config_from_dict, load_config
from psp_opt.campaign.runner import perceived_terrain, run_trial
from psp_opt.campaign.trials import draw_trial, draw_trials, trial_rng
from psp_opt.cli import main
from psp_opt.errors import InvalidParameterError
from psp_opt.terrain.generators import make_terrain

GOOD = {
    "campaign": {"simulator": "reduced", "trials": 24, "seed": 17, "steps": 8},
    "terrain": {"kinds": ["flat", "convex", "inclined"]},
    "push": {
        "step": 3,
        "directions": ["forward", "backward", "outward", "inward"],
        "delta_v_mps": [0.0, 1.2],
        "phase": [0.2, 0.8],
        "duration_s": 0.1,
    },
    "model_error": {
        "mass_fraction": [-0.1, 0.1],
        "friction_coefficient": [0.6, 1.0],
        "terrain_height_noise_m": 0.01,
        "com_position_noise_m": 0.005,
        "com_velocity_noise_mps": 0.02,
        "latency_s": 0.01,
    },
}

ISSUE_TOML = """
[campaign]
simulator = "reduced"
trials = 24
seed = 17
steps = 8
planner = "heuristic"

[terrain]
kinds = ["flat", "convex", "inclined"]

[push]
step = 3
directions = ["forward", "backward", "outward", "inward"]
delta_v_mps = [0.0, 1.2]
phase = [0.2, 0.8]
duration_s = 0.1

[model_error]
mass_fraction = [-0.1, 0.1]
friction_coefficient = [0.6, 1.0]
terrain_height_noise_m = 0.01
com_position_noise_m = 0.005
com_velocity_noise_mps = 0.02
latency_s = 0.01
"""


def _with(path, value):
    d = copy.deepcopy(GOOD)
    *head, last = path
    node = d
    for k in head:
        node = node[k]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return d


_DELETE = object()


def test_the_issue_config_loads_as_written(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(ISSUE_TOML)
    c = load_config(p)
    assert c == config_from_dict(GOOD)
    assert c.push.directions == ("forward", "backward", "outward", "inward")
    errs = c.model_errors()
    assert errs["mass_fraction"].to_list() == [-0.1, 0.1]
    assert errs["terrain_height_noise_m"].fixed and errs["terrain_height_noise_m"].lo == 0.01


@pytest.mark.parametrize(
    "path, value, needle",
    [
        (("campaign", "colour"), "red", "unknown key campaign.colour"),
        (("extra",), {}, "unknown section [extra]"),
        (("push", "delta_v_mps"), [], "empty"),
        (("push", "delta_v_mps"), [1.2, 0.3], "inverted range"),
        (("push", "phase"), [0.2, 1.5], "push.phase must be <= 1.0"),
        (("push", "delta_v_mps"), [-0.5, 1.0], ">= 0"),
        (("model_error", "com_position_noise_m"), -0.01, ">= 0 (a noise)"),
        (("model_error", "latency_s"), [0.02, 0.01], "inverted range"),
        (("model_error", "friction_coefficient"), [0.0, 1.0], "> 0"),
        (("model_error", "mass_fraction"), [-1.0, 0.1], "> -1"),
        (("model_error", "pose_noise"), 0.1, "unknown key model_error.pose_noise"),
        (("push", "directions"), ["forward", "upward"], "unknown 'upward'"),
        (("push", "directions"), [], "non-empty list"),
        (("terrain", "kinds"), ["lava"], "unknown 'lava'"),
        (("campaign", "simulator"), "mujoco", "campaign.simulator"),
        (("campaign", "planner"), "greedy", "campaign.planner"),
        (("campaign", "trials"), 0, "campaign.trials must be an integer >= 1"),
        (("campaign", "steps"), True, "campaign.steps"),
        (("campaign", "seed"), _DELETE, "missing key campaign.seed"),
        (("push", "step"), 7, "push.step 7 out of range"),
    ],
)
def test_bad_configs_are_one_line_errors_with_exit_2(tmp_path, capsys, path, value, needle):
    with pytest.raises(InvalidParameterError, match="."):
        config_from_dict(_with(path, value))
    p = tmp_path / "bad.toml"
    p.write_text(_toml(_with(path, value)))
    rc = main(["sweep", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert needle in err
    assert not (tmp_path / "o").exists()


def _toml(d: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    out = []
    for section, body in d.items():
        out.append(f"[{section}]")
        out += [f"{k} = {val(v)}" for k, v in body.items()]
    return "\n".join(out) + "\n"


def test_drake_applies_every_model_error_and_only_drake_a_com_offset():
    d = _with(("campaign", "simulator"), "drake")
    d["model_error"]["com_offset_m"] = [0.0, 0.02]
    c = config_from_dict(d)
    assert c.simulator == "drake" and len(c.model_error) == 7
    with pytest.raises(InvalidParameterError, match="com_offset_m cannot be applied"):
        config_from_dict(_with(("model_error", "com_offset_m"), 0.01))
    # the offset is drawn after everything else: the other draws are those without it
    a, b = (
        draw_trials(config_from_dict(_with(("campaign", "simulator"), "drake")))[:3],
        (draw_trials(c)[:3]),
    )
    for x, y in zip(a, b, strict=True):
        assert x.height_offsets_m == y.height_offsets_m and x.latency_s == y.latency_s
        assert x.com_offset_m == 0.0 and 0.0 <= y.com_offset_m <= 0.02
        assert -np.pi <= y.com_offset_direction_rad <= np.pi


def test_missing_and_malformed_files(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    p = tmp_path / "broken.toml"
    p.write_text("[campaign\n")
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["sweep-report", str(tmp_path)]) == 2
    assert "no trials.parquet" in capsys.readouterr().err


def test_trial_draws_depend_only_on_campaign_seed_and_index():
    c = config_from_dict(GOOD)
    all_specs = draw_trials(c)
    assert [s.trial for s in all_specs] == list(range(24))
    # any subset, in any order, gives the same specs
    some = draw_trials(c, skip={0, 3, 5})
    assert some == [s for s in all_specs if s.trial not in {0, 3, 5}]
    assert draw_trial(c, 7) == all_specs[7]
    # a seed from SeedSequence(seed, spawn_key=(i,)), distinct per trial
    ss = np.random.SeedSequence(17, spawn_key=(7,))
    assert all_specs[7].seed == int(ss.generate_state(1, dtype=np.uint32)[0])
    assert trial_rng(17, 7)[1] == all_specs[7].seed
    assert len({s.seed for s in all_specs}) == 24
    # another campaign seed draws other trials; the ranges hold
    other = draw_trials(config_from_dict(_with(("campaign", "seed"), 18)))
    assert other[0] != all_specs[0]
    for s in all_specs:
        assert 0.0 <= s.push_delta_v_mps <= 1.2 and 0.2 <= s.push_phase <= 0.8
        assert -0.1 <= s.mass_fraction <= 0.1 and 0.6 <= s.friction_coefficient <= 1.0
        assert s.terrain_kind in ("flat", "convex", "inclined")
        n_blocks = len(make_terrain(s.terrain_kind, 8, s.terrain_seed).blocks)
        assert len(s.height_offsets_m) == n_blocks
    assert {s.push_direction for s in all_specs} == {"forward", "backward", "outward", "inward"}


def test_perceived_terrain_moves_each_block_by_its_offset():
    t = make_terrain("convex", 5, 2)
    off = [0.01, -0.02, 0.0, 0.005, 0.03]
    seen = perceived_terrain(t, off)
    for b0, b1, dz in zip(t.blocks, seen.blocks, off, strict=True):
        np.testing.assert_allclose(b1.corners_W[:, 2] - b0.corners_W[:, 2], dz)
        np.testing.assert_allclose(b1.normal_W, b0.normal_W)


def test_a_trial_that_raises_is_an_error_row_not_an_exception():
    c = config_from_dict(_with(("campaign", "steps"), 4) | {"push": GOOD["push"] | {"step": 1}})
    spec = draw_trial(c, 0)
    from dataclasses import replace

    bad = replace(spec, push_step=9)  # a step the plan does not have: the trial raises
    r = run_trial(bad)
    assert r.outcome == "error"
    assert r.message.startswith("IndexError: ") and "robustness.py" in r.message
    assert r.wall_s > 0.0


def test_a_drake_trial_walks_with_every_model_error_applied():
    pytest.importorskip("pydrake")
    c = config_from_dict(
        {
            "campaign": {"simulator": "drake", "trials": 1, "seed": 2, "steps": 3},
            "terrain": {"kinds": ["flat"]},
            "model_error": {
                "terrain_height_noise_m": 0.005,
                "mass_fraction": 0.1,
                "friction_coefficient": 0.8,
                "com_position_noise_m": 0.002,
                "com_velocity_noise_mps": 0.01,
                "latency_s": 0.004,
                "com_offset_m": 0.01,
            },
        }
    )
    (spec,) = draw_trials(c)
    assert spec.push_direction == "none" and len(spec.height_offsets_m) == 1
    r = run_trial(spec)
    assert r.outcome == "walked", r.message
    assert r.steps_completed == 3 and r.constraint is None
    # the plan was made on a floor perceived |offset| off; the feet land on the true one
    assert r.max_touchdown_error_m >= abs(spec.height_offsets_m[0]) - 2e-3
    assert r.max_touchdown_error_m < 0.05 and 0.0 < r.max_friction_ratio < 0.8
    assert r.model_errors_not_applied == "" and 0.0 <= r.max_stance_slip_m < 0.05


def _grid_config(**push) -> dict:
    d = _with(("campaign", "design"), "grid")
    del d["push"]["delta_v_mps"], d["push"]["phase"]
    d["push"] |= {"phase_grid": [0.2, 0.8], "delta_v_grid_mps": [0.25, 0.5, 1.0]} | push
    return d


def test_a_grid_campaign_runs_each_cell_of_kinds_directions_phases_and_sizes():
    d = _grid_config()
    d["campaign"]["trials"] = 2 * 3 * 4 * 2 * 3  # two repeats of the 72 cells
    d["terrain"]["seed"] = 5
    c = config_from_dict(d)
    specs = draw_trials(c)
    cells = [(s.terrain_kind, s.push_direction, s.push_phase, s.push_delta_v_mps) for s in specs]
    grid = [
        (k, dr, ph, dv)
        for k in ("flat", "convex", "inclined")
        for dr in ("forward", "backward", "outward", "inward")
        for ph in (0.2, 0.8)
        for dv in (0.25, 0.5, 1.0)
    ]
    assert cells == grid + grid
    assert {s.terrain_seed for s in specs} == {5}
    # the model errors are drawn per trial, as in a random campaign: repeats differ
    assert specs[0].mass_fraction != specs[72].mass_fraction
    assert [len(s.height_offsets_m) for s in specs[:72]] == [
        len(make_terrain(k, 8, 5).blocks) for k, *_ in grid
    ]
    # the canonical form round-trips and names the grid, not ranges
    assert config_from_dict(c.to_dict()) == c
    assert "delta_v_mps" not in c.to_dict()["push"]
    assert c.push.delta_v_mps.to_list() == [0.25, 1.0]


def test_a_fixed_terrain_seed_leaves_the_other_draws_of_a_random_campaign():
    free = draw_trials(config_from_dict(GOOD))
    d = copy.deepcopy(GOOD)
    d["terrain"]["seed"] = 3
    fixed = draw_trials(config_from_dict(d))
    for a, b in zip(free, fixed, strict=True):
        assert b.terrain_seed == 3
        assert (a.push_delta_v_mps, a.latency_s, a.terrain_kind) == (
            b.push_delta_v_mps,
            b.latency_s,
            b.terrain_kind,
        )
    # and the default design keeps earlier campaigns' canonical form (their results' key)
    assert "design" not in config_from_dict(GOOD).to_dict()["campaign"]


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"phase_grid": [0.5, 0.2]}, "push.phase_grid must be increasing"),
        ({"phase_grid": [0.5, 1.2]}, "push.phase_grid must be in [0.0, 1.0]"),
        ({"delta_v_grid_mps": []}, "push.delta_v_grid_mps must be a non-empty list"),
        ({"delta_v_grid_mps": [-0.1, 0.2]}, "push.delta_v_grid_mps must be >= 0.0"),
        ({"delta_v_grid_mps": [0.1, "x"]}, "must be a finite number"),
        ({"phase": [0.2, 0.8]}, "push.phase does not apply to design = 'grid'"),
        ({"delta_v_grid_mps": _DELETE}, "missing key push.delta_v_grid_mps"),
        ({"trials": 25}, "multiple of the grid's 72 cells"),
        ({"design": "latin"}, "campaign.design must be one of random, grid"),
        ({"seed_t": -1}, "terrain.seed must be an integer >= 0"),
    ],
)
def test_bad_grid_configs_are_one_line_errors(tmp_path, capsys, change, needle):
    d = _grid_config()
    d["campaign"]["trials"] = 72
    for key, value in change.items():
        where = {"trials": "campaign", "design": "campaign", "seed_t": "terrain"}.get(key, "push")
        key = "seed" if key == "seed_t" else key
        if value is _DELETE:
            del d[where][key]
        else:
            d[where][key] = value
    p = tmp_path / "bad.toml"
    p.write_text(_toml(d))
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_a_random_campaign_refuses_the_grid_keys():
    d = copy.deepcopy(GOOD)
    d["push"]["phase_grid"] = [0.5]
    with pytest.raises(InvalidParameterError, match="push.phase_grid does not apply"):
        config_from_dict(d)
