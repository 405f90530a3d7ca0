"""Fuzz tests of the ``psp`` command line: generated bad input to every command.

Each case asserts the promise of the README's error-handling section (exit code 2, one
line on stderr, no traceback, bounded time and memory, pre-existing outputs untouched; see
``fuzz_support.assert_refused``). The numeric, output-path and file cases run in-process;
the size cases run in one subprocess under an address-space limit, so a refusal that
allocated would fail there instead of grabbing the machine's memory. Drake appears only in
two cheap cases (a bad plan file and a missing Drake).
"""

from __future__ import annotations

import importlib.util
import io
import json
import math
import os
import re
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fuzz_support import KEEP, assert_refused, prepare_outputs, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psp_opt.files import FIGURE_SUFFIXES

FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
"""Hypothesis settings of every fuzz test: deterministic, 60 cases each."""

SEED_MAX = 2**32 - 1


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A folder with pre-existing outputs, a good plan, a good policy and a campaign."""
    d = tmp_path_factory.mktemp("fuzz")
    prepare_outputs(d)
    rc, _, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--steps", "3", "--out", d / "good_plan.json"]
    )
    assert rc == 0, err
    from psp_opt.control.policy import build_policy

    build_policy().save(d / "good_policy.npz")
    (d / "campaign").mkdir()
    return d


def _keep(work: Path, name: str = "keep.json") -> str:
    return str(work / name)


# --- numbers ------------------------------------------------------------------------------

BAD_TEXT = [
    "",
    " ",
    "abc",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e309",
    "-1e309",
    "0x10",
    "1,5",
    "1..2",
    "--",
    "\u221e",
    "1e",
    "e5",
    "None",
    "True",
    "[1]",
]


def _bad_int(lo: int | None, hi: int | None):
    """Text that is not an integer in [lo, hi]."""
    out = [st.sampled_from(BAD_TEXT), st.floats(allow_nan=True).map(lambda v: f"{v!r}0.5")]
    if lo is not None:
        out.append(st.integers(max_value=lo - 1).map(str))
    if hi is not None:
        out.append(st.integers(min_value=hi + 1).map(str))
    return st.one_of(*out)


def _bad_float(lo: float | None, hi: float | None):
    """Text that is not a finite number in [lo, hi]."""
    out = [st.sampled_from(BAD_TEXT), st.sampled_from(["nan", "inf", "-inf", "1e400"])]
    if lo is not None:
        out.append(st.floats(max_value=lo, exclude_max=True, allow_nan=False).map(repr))
    if hi is not None:
        out.append(st.floats(min_value=hi, exclude_min=True, allow_nan=False).map(repr))
    return st.one_of(*out)


def _numeric_cases():
    """``(command argv (without the option), option, bad-value strategy)``."""
    plan = ["plan", "--terrain", "flat", "--steps", "3", "--out", "{keep}"]
    push = [
        "push",
        "--terrain",
        "flat",
        "--steps",
        "6",
        "--push-step",
        "2",
        "--delta-v",
        "0.3",
        "--out",
        "{keep}",
    ]
    opt = ["optimize", "--terrain", "flat", "--steps", "3", "--out", "{keep}"]
    sim = ["simulate", "--steps", "3", "--out", "{keep}"]
    demo = ["demo", "--out-dir", "{dir}/demo"]
    sweep = ["sweep", "{dir}/campaign.toml", "--out", "{dir}/campaign"]
    report = ["sweep-report", "{dir}/campaign"]
    return [
        (plan, "--steps", _bad_int(1, None)),
        (plan, "--seed", _bad_int(0, SEED_MAX)),
        (plan, "--speed", _bad_float(0.05, 2.0)),
        (plan, "--dt", _bad_float(1e-6, 0.1)),
        (push, "--steps", _bad_int(2, None)),
        (push, "--seed", _bad_int(0, SEED_MAX)),
        (push, "--push-step", _bad_int(0, 4)),
        (push, "--phase", _bad_float(0.0, 1.0)),
        (push, "--delta-v", _bad_float(-10.0, 10.0)),
        (push, "--force", _bad_float(-1e4, 1e4)),
        (opt, "--steps", _bad_int(2, 200)),
        (opt, "--seed", _bad_int(0, SEED_MAX)),
        (opt, "--speed", _bad_float(0.05, 2.0)),
        (opt, "--robustness-weight", _bad_float(0.0, 1e4)),
        (sim, "--steps", _bad_int(1, None)),
        (sim, "--seed", _bad_int(0, SEED_MAX)),
        (demo, "--seed", _bad_int(0, SEED_MAX)),
        (demo, "--robustness-weight", _bad_float(0.0, 1e4)),
        (sweep, "--workers", _bad_int(1, None)),
        (sweep, "--limit", _bad_int(1, None)),
        (report, "--dv-bins", _bad_int(1, None)),
        (report, "--error-bins", _bad_int(1, None)),
    ]


NUMERIC = _numeric_cases()


def _fill(argv, work: Path):
    return [a.format(keep=_keep(work), dir=work) for a in argv]


@FUZZ
@given(data=st.data())
def test_bad_numbers_are_refused(work, data):
    argv, option, values = data.draw(st.sampled_from(NUMERIC), label="case")
    value = data.draw(values, label="value")
    assert_refused([*_fill(argv, work), f"{option}={value}"], work)


@FUZZ
@given(x=_bad_float(-100.0, 100.0), xd=_bad_float(-50.0, 50.0), which=st.integers(0, 2))
def test_bad_recover_initial_states_are_refused(work, x, xd, which):
    pair = [x, xd] if which == 0 else [x, "0.7"] if which == 1 else ["1.1", xd]
    assert_refused(["recover", "--initial", *pair, "--out", _keep(work)], work)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("step=1,force=nan", "finite"),
        ("step=1,force=1e308", "within"),
        ("step=1,force=100,duration=nan", "finite"),
        ("step=1,force=100,duration=1e9", "within"),
        ("step=99,force=100", "outside"),
        ("step=1,force=100,phase=2", "phase"),
        ("step=x,force=100", "integer"),
        ("force=100", "lacks step"),
    ],
)
def test_bad_drake_pushes_are_refused_before_the_simulation(work, spec, needle):
    pytest.importorskip("pydrake")
    plan = str(work / "good_plan.json")
    assert_refused(["simulate", "--plan", plan, "--push", spec, "--out", _keep(work)], work, needle)


# --- output paths -------------------------------------------------------------------------


def _output_commands(work: Path):
    """``(argv before the outputs, {flag: is_figure})`` of every command that writes."""
    plan = str(work / "good_plan.json")
    return [
        (["plan", "--terrain", "flat", "--steps", "3"], {"--out": False, "--plot": True}),
        (
            ["push", "--terrain", "flat", "--steps", "6", "--push-step", "2", "--delta-v", "0.3"],
            {"--out": False, "--plot": True},
        ),
        (["optimize", "--terrain", "flat", "--steps", "3"], {"--out": False, "--plot": True}),
        (["recover", "--initial", "1.1", "0.7"], {"--out": False, "--plot": True}),
        (["policy"], {"--out": False}),
        (["simulate", "--steps", "3"], {"--out": False, "--plot": True, "--record": False}),
        (["playback", plan], {"--record": False}),
    ]


def _bad_outputs(work: Path):
    """Strategy: ``(path, description)`` of an output path that breaks the rule."""
    return st.one_of(
        st.just(""),
        st.just(str(work)),
        st.just(str(work / "campaign")),
        st.just(str(work / "sub") + "/"),
        st.just(str(work / "keep.json" / "x.json")),
        st.just(str(work / "keep.png" / "deeper" / "x.json")),
        st.text(min_size=1, max_size=8).map(lambda s: str(work / "keep.json") + "/" + s),
    )


@FUZZ
@given(data=st.data())
def test_bad_output_paths_are_refused_before_any_work(work, data):
    argv, flags = data.draw(st.sampled_from(_output_commands(work)), label="command")
    flag = data.draw(st.sampled_from(sorted(flags)), label="flag")
    bad = data.draw(_bad_outputs(work), label="path")
    outs = []
    for f in flags:
        if f == flag:
            outs += [f, bad]
        elif f == "--out":
            outs += [f, _keep(work)]
    assert_refused([*argv, *outs], work)


@FUZZ
@given(suffix=st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789", max_size=5))
def test_figures_need_a_figure_suffix(work, suffix):
    if "." + suffix.lower() in FIGURE_SUFFIXES:
        return
    bad = str(work / f"figure.{suffix}") if suffix else str(work / "figure")
    for argv in (
        ["plan", "--terrain", "flat", "--steps", "3", "--out", _keep(work), "--plot", bad],
        ["recover", "--initial", "1.1", "0.7", "--out", _keep(work), "--plot", bad],
    ):
        assert_refused(argv, work, "suffix")


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--terrain", "flat", "--steps", "3", "--out", "{keep}", "--plot", "{keep}"],
        ["demo", "--out-dir", "{keep}"],
        ["demo", "--out-dir", "{keep}/x"],
        ["sweep", "{dir}/campaign.toml", "--out", "{keep}"],
        ["sweep-report", "{dir}/campaign", "--report-dir", "{keep}"],
    ],
)
def test_clashing_and_non_folder_outputs(work, argv):
    assert_refused(_fill(argv, work), work)


def test_a_full_disk_leaves_the_old_file(work, monkeypatch):
    """ENOSPC while the plan is written: the old file stays, no temporary file is left."""
    import psp_opt.files as files

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    err = assert_refused(["plan", "--terrain", "flat", "--steps", "3", "--out", _keep(work)], work)
    assert "No space left" in err
    err = assert_refused(["policy", "--out", _keep(work, "keep.npz")], work)
    assert "No space left" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert_refused(
            ["plan", "--terrain", "flat", "--steps", "3", "--out", ro / "p.json"],
            tmp_path,
            "not writable",
        )
    finally:
        ro.chmod(0o700)


def test_concurrent_writers_leave_a_valid_file(tmp_path):
    """Two writers of one output: the file is always one writer's complete document."""
    from psp_opt.files import write_json

    target = tmp_path / "shared.json"
    docs = [{"writer": w, "data": list(range(20000 * (w + 1)))} for w in range(2)]
    write_json(target, docs[0])
    stop = threading.Event()
    seen = []

    def writer(doc):
        for _ in range(15):
            write_json(target, doc)

    def reader():
        while not stop.is_set():
            seen.append(json.loads(target.read_text())["writer"])

    threads = [threading.Thread(target=writer, args=(d,)) for d in docs]
    r = threading.Thread(target=reader)
    r.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    r.join()
    assert json.loads(target.read_text())["writer"] in (0, 1)
    assert set(seen) <= {0, 1} and seen
    assert [p.name for p in tmp_path.iterdir()] == ["shared.json"]


def test_no_nan_reaches_json(tmp_path):
    from psp_opt.files import write_json

    write_json(tmp_path / "x.json", {"a": math.nan, "b": [1.0, math.inf], "c": {"d": -math.inf}})
    text = (tmp_path / "x.json").read_text()
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": {"d": None}}


# --- files --------------------------------------------------------------------------------

JSON_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=6),
)
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=5)
    ),
    max_leaves=20,
)
BAD_NUMBERS = st.one_of(
    st.sampled_from(["0.2", "x", True, None, [], {}, 1e300, -1e300, 10**30]),
    st.text(max_size=4),
)


def _corner_rows(bad):
    good = [[-0.2, -0.5, 0.0], [0.2, -0.5, 0.0], [0.2, 0.5, 0.0], [-0.2, 0.5, 0.0]]
    return st.tuples(st.integers(0, 3), st.integers(0, 2), bad).map(
        lambda t: [[bad_or(x, t, i, j) for j, x in enumerate(r)] for i, r in enumerate(good)]
    )


def bad_or(x, t, i, j):
    return t[2] if (i, j) == (t[0], t[1]) else x


def _terrain_texts():
    """Strategy: ``(suffix, bytes)`` of a terrain file that is not a valid terrain."""
    blocks = _corner_rows(BAD_NUMBERS).map(lambda c: json.dumps({"blocks": [{"corners": c}]}))
    nan = st.sampled_from(["NaN", "Infinity", "-Infinity"]).map(
        lambda v: '{"blocks": [{"corners": [[' + v + ",0,0],[1,0,0],[1,1,0],[0,1,0]]}]}"
    )
    structure = JSON_VALUES.filter(
        lambda v: not (isinstance(v, dict) and isinstance(v.get("blocks"), list) and v["blocks"])
    ).map(json.dumps)
    return st.one_of(
        st.binary(max_size=64).map(lambda b: (".json", b"\xff" + b)),
        st.binary(max_size=64).map(lambda b: (".toml", b + b"\x00")),
        st.text(max_size=40).map(lambda t: (".toml", ("[[blocks]\n" + t).encode())),
        st.one_of(blocks, nan, structure).map(lambda t: (".json", t.encode())),
        blocks.map(lambda t: (".json", t[: len(t) // 2].encode())),  # truncated
    )


@FUZZ
@given(case=_terrain_texts())
def test_bad_terrain_files(work, case):
    suffix, data = case
    f = work / f"terrain{suffix}"
    f.write_bytes(data)
    assert_refused(["plan", "--terrain-file", f, "--steps", "2", "--out", _keep(work)], work)


def _keyframe_texts():
    row = st.fixed_dictionaries(
        {"apex_velocity": st.floats(0.3, 0.6)},
        optional={"apex_height": st.floats(0.9, 1.1), "heading": st.floats(-0.1, 0.1)},
    )
    bad_row = st.tuples(
        st.sampled_from(["apex_velocity", "apex_height", "heading", "turnaround_offset"]),
        st.one_of(BAD_NUMBERS, st.sampled_from([1e308, -1e308, 6.0])),
    ).filter(lambda kv: not (kv[0] == "turnaround_offset" and kv[1] is None))  # null: none
    bad_row = bad_row.map(lambda kv: {"apex_velocity": 0.5, kv[0]: kv[1]})
    docs = st.tuples(st.lists(row, min_size=2, max_size=2), bad_row).map(
        lambda t: json.dumps({"keyframes": [t[0][0], t[1], t[0][1]]})
    )
    negative = st.floats(-2.0, -0.01).map(
        lambda v: json.dumps({"keyframes": [{"apex_velocity": v}] * 3})
    )
    return st.one_of(
        docs.map(lambda t: (".json", t.encode())),
        negative.map(lambda t: (".json", t.encode())),
        st.binary(max_size=32).map(lambda b: (".toml", b"\x80" + b)),
        JSON_VALUES.filter(lambda v: not isinstance(v, dict | list)).map(
            lambda v: (".json", json.dumps(v).encode())
        ),
    )


@FUZZ
@given(case=_keyframe_texts())
def test_bad_keyframe_files(work, case):
    suffix, data = case
    f = work / f"keyframes{suffix}"
    f.write_bytes(data)
    argv = [
        "plan",
        "--terrain",
        "flat",
        "--keyframes-file",
        f,
        "--steps",
        "3",
        "--out",
        _keep(work),
    ]
    assert_refused(argv, work)


DP_FIELDS = [
    "mass_kg",
    "foot_m",
    "omega_ref",
    "stage_start_m",
    "stage_step_m",
    "state_step_mps",
    "alpha",
    "beta",
    "epsilon",
    "discount",
    "apex_velocity_mps",
]


def _dp_configs():
    value = st.one_of(
        st.sampled_from(['"0.2"', "true", "nan", "inf", "-inf", "[1, 2]", '"x"', "{ a = 1 }"]),
    )
    field = st.tuples(st.sampled_from(DP_FIELDS), value).map(lambda kv: f"{kv[0]} = {kv[1]}\n")
    tiny = st.sampled_from(["stage_step_m", "state_step_mps"]).map(lambda k: f"{k} = 1e-12\n")
    pair = st.sampled_from(["omega_range", "tau_range", "control_resolution"]).map(
        lambda k: f'{k} = ["a", 1]\n'
    )
    big = st.just("control_resolution = [3000, 3000]\n")
    unknown = (
        st.text(alphabet="abcxyz_", min_size=1, max_size=8)
        .filter(lambda k: k not in DP_FIELDS and k != "dp")
        .map(lambda k: f"{k} = 1\n")
    )
    body = st.one_of(field, tiny, pair, big, unknown).map(lambda t: ("[dp]\n" + t).encode())
    return st.one_of(
        body,
        st.binary(max_size=32).map(lambda b: b"\xfe" + b),
        st.text(max_size=20).map(lambda t: ("[dp\n" + t).encode()),
    )


@FUZZ
@given(data=_dp_configs())
def test_bad_dp_configs(work, data):
    f = work / "dp.toml"
    f.write_bytes(data)
    assert_refused(["policy", "--config", f, "--out", _keep(work, "keep.npz")], work)


@FUZZ
@given(
    data=st.one_of(
        st.binary(max_size=32).map(lambda b: b"\xc3" + b),
        st.text(max_size=20).map(lambda t: ("[campaign\n" + t).encode()),
        st.text(alphabet="abcxyz_", min_size=1, max_size=8).map(lambda k: f"{k} = 1\n".encode()),
    )
)
def test_bad_campaign_configs(work, data):
    f = work / "campaign.toml"
    f.write_bytes(data)
    assert_refused(["sweep", f, "--out", work / "campaign"], work)


def _policy_bytes(work: Path):
    good = (work / "good_policy.npz").read_bytes()

    def npz(**arrays):
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    with np.load(work / "good_policy.npz") as d:
        fields = {k: d[k] for k in d.files}
    missing = st.sampled_from(sorted(fields)).map(
        lambda k: npz(**{n: v for n, v in fields.items() if n != k})
    )
    wrong = st.sampled_from(["value", "omega", "tau", "stages_m"]).map(
        lambda k: npz(**{**fields, k: fields[k][..., :-1]})
    )
    nan = st.sampled_from(["omega", "tau"]).map(
        lambda k: npz(**{**fields, k: np.full_like(fields[k], np.nan)})
    )
    huge = st.just(
        npz(
            **{
                **fields,
                "parameters": np.array(json.dumps({"stage_step_m": 1e-9, "state_step_mps": 1e-9})),
            }
        )
    )
    return st.one_of(
        st.integers(0, len(good) - 1).map(lambda n: good[:n]),  # truncated
        st.binary(max_size=64),
        missing,
        wrong,
        nan,
        huge,
    )


def _object_npz() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        arr = io.BytesIO()
        np.save(arr, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        z.writestr("format.npy", arr.getvalue())
    return buf.getvalue()


@FUZZ
@given(data=st.data())
def test_bad_policy_files(work, data):
    blob = data.draw(st.one_of(_policy_bytes(work), st.just(_object_npz())), label="npz")
    f = work / "policy_in.npz"
    f.write_bytes(blob)
    assert_refused(
        ["recover", "--initial", "1.1", "0.7", "--policy", f, "--out", _keep(work)], work
    )


def _plan_mutations(doc: dict):
    """Strategy: JSON text of a mutated plan that must be refused."""
    n = len(doc["samples"]["t"])
    series = ["com", "com_velocity", "com_acceleration", "flywheel_torque"]

    def put(path, value):
        d = json.loads(json.dumps(doc))
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        return d

    sample_value = st.tuples(
        st.sampled_from(series),
        st.integers(0, n - 1),
        st.integers(0, 2),
        st.sampled_from([1e12, -1e12, "x", None, []]),
    ).map(lambda t: json.dumps(put(["samples", t[0], t[1], t[2]], t[3])))
    nan_literal = st.tuples(st.sampled_from(series), st.integers(0, n - 1)).map(
        lambda t: json.dumps(put(["samples", t[0], t[1], 0], math.nan))
    )
    foot = st.tuples(
        st.integers(0, len(doc["steps"]) - 1),
        st.integers(0, 2),
        st.sampled_from([math.nan, 50.0, -50.0, 3.0, None]),
    ).map(lambda t: json.dumps(put(["steps", t[0], "foot", t[1]], t[2])))
    far_com = st.integers(0, n - 1).map(
        lambda i: json.dumps(put(["samples", "com", i], [doc["samples"]["com"][i][0] + 5.0, 0, 1]))
    )
    time_back = st.integers(1, n - 1).map(
        lambda i: json.dumps(put(["samples", "t", i], doc["samples"]["t"][i - 1]))
    )
    short = st.sampled_from(series + ["t"]).map(
        lambda k: json.dumps(put(["samples", k], doc["samples"][k][:-1]))
    )
    missing = st.sampled_from(["steps", "samples", "terrain", "format"]).map(
        lambda k: json.dumps({kk: v for kk, v in doc.items() if kk != k})
    )
    text = json.dumps(doc)
    truncated = st.integers(1, len(text) - 1).map(lambda i: text[:i])
    return st.one_of(
        sample_value,
        nan_literal,
        foot,
        far_com,
        time_back,
        short,
        missing,
        truncated,
        JSON_VALUES.map(json.dumps),
    )


@FUZZ
@given(data=st.data())
def test_bad_plan_files_for_playback(work, data):
    pytest.importorskip("pydrake")
    doc = json.loads((work / "good_plan.json").read_text())
    text = data.draw(_plan_mutations(doc), label="plan")
    f = work / "plan_in.json"
    f.write_text(text)
    assert_refused(["playback", f, "--record", _keep(work, "keep.html")], work)


STEP_NUMBER_FIELDS = [
    ["index"],
    ["block"],
    ["heading"],
    ["omega"],
    ["apex_velocity"],
    ["apex_height"],
    ["orbital_energy"],
    ["lateral_apex_offset"],
    ["touchdown_time"],
    ["liftoff_time"],
    ["transition_time"],
    ["foot", 0],
    ["surface", 2],
    ["transition_com", 1],
    ["transition_com_velocity", 0],
    ["apex", "keyed", "height"],
    ["apex", "achieved", "velocity"],
]
"""Paths of a (first) step's numbers in psp-plan/1."""


def _step_number_mutations(doc: dict):
    """Strategy: ``(text, step, field)`` of a plan with one step number given as a string
    (``"0.1"``), a boolean or another non-number."""

    def mutate(t):
        path, k, bad = t
        d = json.loads(json.dumps(doc))
        node = d["steps"][k]
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = bad(node[path[-1]])
        return json.dumps(d), k, path[0]

    return st.tuples(
        st.sampled_from(STEP_NUMBER_FIELDS),
        st.integers(0, len(doc["steps"]) - 2),  # the last step has null transitions
        st.sampled_from([str, lambda v: True, lambda v: [v], lambda v: {"v": v}]),
    ).map(mutate)


@FUZZ
@given(data=st.data())
def test_step_numbers_given_as_strings_are_refused_on_load(work, data):
    from psp_opt.errors import FileFormatError
    from psp_opt.plan import Plan

    doc = json.loads((work / "good_plan.json").read_text())
    text, k, name = data.draw(_step_number_mutations(doc), label="plan")
    f = work / "plan_step.json"
    f.write_text(text)
    with pytest.raises(FileFormatError) as info:
        Plan.from_json(f)
    msg = str(info.value)
    assert "\n" not in msg and f"plan step {k} {name}" in msg, msg


@pytest.mark.parametrize(
    ("path", "bad", "needle"),
    [
        (["omega"], "3.1", "plan step 1 omega must be a number, got '3.1'"),
        (["heading"], "0.1", "plan step 1 heading must be a number, got '0.1'"),
        (["foot", 0], "0.1", "plan step 1 foot must be a list of 3 numbers"),
        (["index"], 1.0, "plan step 1 index must be an integer, got 1.0"),
        (["turnaround"], False, None),  # not a number field: still accepted
    ],
)
def test_step_number_strings_regressions(work, path, bad, needle):
    from psp_opt.errors import FileFormatError
    from psp_opt.plan import Plan

    doc = json.loads((work / "good_plan.json").read_text())
    node = doc["steps"][1]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = bad
    f = work / "plan_step.json"
    f.write_text(json.dumps(doc))
    if needle is None:
        Plan.from_json(f)
        return
    with pytest.raises(FileFormatError, match=re.escape(needle)):
        Plan.from_json(f)
    if importlib.util.find_spec("pydrake") is not None:
        assert_refused(["playback", f, "--record", _keep(work, "keep.html")], work, needle)


def test_every_plan_the_package_writes_loads(work):
    from psp_opt.plan import Plan

    d = work / "written"
    d.mkdir(exist_ok=True)
    runs = {
        "planned.json": ["plan", "--terrain", "stairs", "--steps", "5", "--seed", "3"],
        "backward.json": ["plan", "--terrain", "flat", "--steps", "4", "--backward"],
        "optimised.json": ["optimize", "--terrain", "flat", "--steps", "3"],
        "pushed.json": ["push", "--terrain", "flat", "--steps", "6", "--push-step", "2"]
        + ["--force", "60", "--duration", "0.1", "--direction", "lateral"],
    }
    for name, argv in runs.items():
        rc, _, err, _ = run_cli([*argv, "--out", d / name])
        assert rc == 0, (argv, err)
        plan = Plan.from_json(d / name)
        assert plan.steps and len(plan.samples) > 1


@pytest.mark.parametrize("blob", [b"\xff\xfe\x00\x01", b"", b"{", b"[]", b"NaN"])
def test_binary_and_empty_plan_files(work, blob):
    pytest.importorskip("pydrake")
    f = work / "plan_bin.json"
    f.write_bytes(blob)
    assert_refused(["simulate", "--plan", f, "--out", _keep(work)], work)


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--terrain-file", "{dir}", "--steps", "3", "--out", "{keep}"],
        ["plan", "--terrain-file", "{dir}/none.toml", "--steps", "3", "--out", "{keep}"],
        [
            "plan",
            "--terrain",
            "flat",
            "--keyframes-file",
            "{dir}",
            "--steps",
            "3",
            "--out",
            "{keep}",
        ],
        ["policy", "--config", "{dir}", "--out", "{keep}"],
        ["recover", "--initial", "1", "0.7", "--policy", "{dir}", "--out", "{keep}"],
        ["sweep", "{dir}", "--out", "{dir}/campaign"],
        ["sweep-report", "{dir}/campaign"],
    ],
)
def test_folders_and_missing_files_as_inputs(work, argv):
    assert_refused(_fill(argv, work), work)


def test_without_drake_the_sim_commands_say_how_to_install_it(work, monkeypatch):
    monkeypatch.setitem(sys.modules, "pydrake", None)  # import pydrake raises ImportError
    plan = str(work / "good_plan.json")
    for argv in (["simulate", "--plan", plan, "--out", _keep(work)], ["playback", plan]):
        assert_refused(argv, work, "pip install")


def test_meaningless_successes_are_refused(work):
    keep = _keep(work)
    assert_refused(
        ["plan", "--terrain", "flat", "--steps", "3", "--speed", "-0.6", "--out", keep],
        work,
        "--speed",
    )
    assert_refused(["demo", "--robustness-weight", "-1", "--out-dir", work / "demo"], work)
    assert not (work / "demo").exists()  # validated before any work


def test_solver_failure_is_an_error_unless_a_fallback_is_allowed(work, monkeypatch):
    """IPOPT stopping without success (but with no violated constraint) is exit 2."""
    import psp_opt.optim.keyframe_nlp as knlp

    real = knlp.KeyframeNlp.solve

    def failing(self, data, start):
        sol = real(self, data, start)
        import dataclasses

        return dataclasses.replace(sol, success=False, status="Invalid_Number_Detected")

    monkeypatch.setattr(knlp.KeyframeNlp, "solve", failing)
    err = assert_refused(
        ["optimize", "--terrain", "flat", "--steps", "3", "--out", _keep(work)], work
    )
    assert "Invalid_Number_Detected" in err and "--allow-fallback" in err


# --- sizes, in a subprocess under a memory limit --------------------------------------------

SIZE_CASES = [
    (["plan", "--terrain", "flat", "--steps", "100000"], "plan samples"),
    (["plan", "--terrain", "flat", "--steps", str(2**62)], "plan samples"),
    (["plan", "--terrain", "flat", "--steps", "25", "--dt", "2e-6"], "plan samples"),
    (
        ["push", "--terrain", "flat", "--steps", "100000", "--push-step", "2", "--delta-v", "0.3"],
        "plan samples",
    ),
    (["optimize", "--terrain", "flat", "--steps", "2000"], "NLP variables"),
    (["policy", "--config", "{dir}/tiny_stage.toml"], "DP table entries"),
    (["policy", "--config", "{dir}/tiny_state.toml"], "DP table entries"),
    (["policy", "--config", "{dir}/controls.toml"], "DP work"),
]

CHILD = r"""
import contextlib, io, json, resource, sys, time
resource.setrlimit(resource.RLIMIT_AS, (__AS_LIMIT__, __AS_LIMIT__))
from psp_opt.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    out.append([rc, err.getvalue(), time.perf_counter() - t0])
print(json.dumps([*out, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss]))
"""

AS_LIMIT = 3 * 2**30
"""Address-space limit of the size cases' subprocess (bytes): far below what the refused jobs
would allocate (7-75 GB)."""


def test_size_limits_refuse_before_allocating(work):
    (work / "tiny_stage.toml").write_text("[dp]\nstage_step_m = 1e-9\n")
    (work / "tiny_state.toml").write_text("[dp]\nstate_step_mps = 1e-10\n")
    (work / "controls.toml").write_text("[dp]\ncontrol_resolution = [3000, 3000]\n")
    keep = work / "keep.json"
    cases = [[*_fill(a, work), "--out", str(keep)] for a, _ in SIZE_CASES]
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-c", CHILD.replace("__AS_LIMIT__", str(AS_LIMIT)), json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=Path(__file__).parent.parent,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    *results, peak_kb = json.loads(proc.stdout.strip().splitlines()[-1])
    for (argv, needle), (rc, err, _) in zip(SIZE_CASES, results, strict=True):
        assert rc == 2 and err.count("\n") == 1 and needle in err, (argv, rc, err)
        assert "limit" in err and "--allow-large" in err, err
    assert keep.read_bytes() == KEEP
    # the child's own peak (KiB): its imports and the refused jobs reach 1.1 GB here, the
    # refused jobs alone would have taken 4-75 GiB
    assert peak_kb < 2_000_000, peak_kb


def test_allow_large_lifts_a_limit_and_announces_the_job():
    from psp_opt.errors import SizeLimitError
    from psp_opt.sizes import check_size

    with pytest.raises(SizeLimitError, match="the estimate 2e\\+03 exceeds the limit 1e\\+03"):
        check_size("things", 2000, 1000)
    lines = []
    assert check_size("things", 2000, 1000, allow_large=True, announce=lines.append) == 2000
    assert lines == ["large job: things 2e+03 (limit 1e+03 lifted by --allow-large)"]
    assert check_size("things", 10**400, 1000, allow_large=True) == math.inf


@pytest.mark.parametrize(
    ("argv", "bar", "limit"),
    [
        (["policy"], "DP stages", "MAX_DP_TABLE_ENTRIES"),
        (["plan", "--terrain", "flat", "--steps", "3"], "psp plan", "MAX_PLAN_SAMPLES"),
        (["optimize", "--terrain", "flat", "--steps", "3"], "psp optimize", "MAX_NLP_VARIABLES"),
        (
            ["push", "--terrain", "flat", "--steps", "6", "--push-step", "2", "--delta-v", "0.3"],
            "psp push",
            "MAX_PLAN_SAMPLES",
        ),
    ],
)
def test_a_large_job_shows_progress_and_a_small_one_does_not(
    tmp_path, monkeypatch, argv, bar, limit
):
    import psp_opt.sizes as sizes

    out = tmp_path / ("p.npz" if argv[0] == "policy" else "p.json")
    rc, small_out, small_err, _ = run_cli([*argv, "--out", out])
    assert rc == 0 and small_err == "" and "large job" not in small_out, small_err
    monkeypatch.setattr(sizes, limit, 10)  # the same job, now above a (lowered) limit
    monkeypatch.setattr(sizes, "PROGRESS_DELAY_S", 0.0)
    rc, large_out, err, _ = run_cli([*argv, "--allow-large", "--out", out])
    assert rc == 0, err
    assert large_out.startswith("large job: ") and "--allow-large" in large_out
    assert large_out.split("\n", 1)[1].split("\n")[1:] == small_out.split("\n")[1:]
    assert bar in err and "100%" in err and "Traceback" not in err, err


@pytest.mark.parametrize("n", [2, 7])
def test_the_nlp_size_estimate_is_exact(n):
    from psp_opt.optim.keyframe_nlp import KeyframeNlp
    from psp_opt.sizes import nlp_variables_estimate

    assert nlp_variables_estimate(n) == KeyframeNlp(n).n_variables


def test_the_dp_size_estimates_bound_the_grids():
    from psp_opt.control.dp import DPParameters
    from psp_opt.sizes import dp_estimates

    for kw in ({}, {"stage_step_m": 0.007}, {"state_step_mps": 0.0125, "state_max_mps": 1.505}):
        p = DPParameters(**kw)
        est = dp_estimates(p)
        n, s = len(p.stage_grid()) - 1, len(p.state_grid())
        assert (n + 1) * s <= est["table entries"] <= (n + 2) * (s + 1)
