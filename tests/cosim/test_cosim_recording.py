"""The rerun recording read back: its name and properties, s, V̇, the bound W, the overlays;
``--spawn`` without a display."""

from __future__ import annotations

import json
import math
import time
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main


def _chunks(path, store=None):
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        return list(reader.stream(store=store(reader) if store else None))


def _properties(path) -> dict[str, dict]:
    """/__properties/<key> -> {field: value} (plain values for one-element lists)."""
    out: dict[str, dict] = {}
    for chunk in _chunks(path):
        if not chunk.entity_path.startswith("/__properties"):
            continue
        key = chunk.entity_path.removeprefix("/__properties").strip("/") or "info"
        for row in chunk.to_record_batch().to_pylist():
            row.pop("rerun.controls.RowId", None)
            out.setdefault(key, {}).update(
                {k: v[0] if isinstance(v, list) and len(v) == 1 else v for k, v in row.items()}
            )
    return out


def _scalars(path, entity) -> tuple[np.ndarray, np.ndarray]:
    t, v = [], []
    for chunk in _chunks(path):
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            t.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
            v.append(batch.column("Scalars:scalars").flatten().to_numpy())
    return np.concatenate(t), np.concatenate(v)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, short_toml, fmus):
    rrd = tmp_path_factory.mktemp("recording") / "run.rrd"
    res = CliRunner().invoke(
        main,
        ["cosim", str(short_toml), "--rrd", str(rrd), "--json", "--no-progress",
         "--controller", str(fmus.controller), "--plant", str(fmus.plant)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout), rrd


def test_recording_is_named_and_carries_scenario_run_and_metrics(recorded, short_toml):
    report, rrd = recorded
    props = _properties(rrd)
    name = report["scenario"]  # the TOML's own name
    assert props["info"]["RecordingInfo:name"] == f"vatc cosim {name}"
    assert props["scenario"]["name"] == name and props["scenario"]["source"] == str(short_toml)
    assert props["scenario"]["toml"] == short_toml.read_text(encoding="utf-8")
    assert props["run"]["step"] == 1e-3 and props["run"]["order"] == "gauss-seidel"
    assert props["run"]["horizon"] == 0.5 and props["run"]["kp"] == 100.0
    assert props["run"]["law"].startswith("λ(t) = 20")
    for key in ("iae", "ise", "final_error", "tail_rms_error"):
        assert props["metrics"][key] == pytest.approx(
            report["runs"]["cosim"]["metrics"][key], rel=1e-15
        )


def test_s_v_dot_and_the_invariance_bound(recorded, paper):
    _, rrd = recorded
    t, s1 = _scalars(rrd, "/filtered/s1")
    assert len(t) == 501 and np.isfinite(s1).all()
    tv, v = _scalars(rrd, "/lyapunov/V")
    td, v_dot = _scalars(rrd, "/lyapunov_rate/V_dot")
    np.testing.assert_allclose(td, tv[1:], atol=1e-12)  # from t_1 on
    np.testing.assert_allclose(v_dot, np.diff(v) / 1e-3, rtol=1e-9, atol=1e-9)
    # the paper's gains fail λ1, λ2 > 0: W is the μ = 0 bound V(0) + ∫ r, r = ½ d²/γ λ(t),
    # d = θ̂(0) − θ = 7 − 10, γ = 2, λ = 20 e^(−t): W(t) = V(0) + 2.25 · 20 (1 − e^(−t))
    tw, w = _scalars(rrd, "/lyapunov/bound")
    np.testing.assert_allclose(tw, tv, atol=1e-12)
    closed = v[0] + 0.5 * (7.0 - 10.0) ** 2 / 2.0 * 20.0 * (1.0 - np.exp(-tw))
    np.testing.assert_allclose(w, closed, rtol=1e-7)
    assert w[0] == v[0] and math.isclose(paper.theta_hat0[0], 7.0)
    # issue 22: no constant was certified for it, and the recording says so
    assert _properties(rrd)["run"]["bound"].startswith("μ = 0 bound V(0) + ∫ r (no constants")


def test_the_certified_bound_only_when_asked(tmp_path, short_toml, fmus):
    """--certified-bound: the constants certified first (a line each with --progress), the
    recording names them; the paper's gains fail λ1, λ2 > 0, so W is the same μ = 0 bound."""
    rrd = tmp_path / "certified.rrd"
    res = CliRunner().invoke(
        main,
        ["cosim", str(short_toml), "--rrd", str(rrd), "--progress", "--certified-bound",
         "--controller", str(fmus.controller), "--plant", str(fmus.plant)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    lines = res.stderr.splitlines()
    assert "certifying the verification constants for the bound W" in lines[0], lines
    assert any("certified λM{M} = 20.52" in line for line in lines), lines
    assert _properties(rrd)["run"]["bound"] == (
        "certified constants; λ1, λ2 > 0 fail: the μ = 0 bound V(0) + ∫ r"
    )
    plain = CliRunner().invoke(main, ["cosim", str(short_toml), "--rrd", str(tmp_path / "p.rrd"),
                                      "--controller", str(fmus.controller),
                                      "--plant", str(fmus.plant), "--progress"])  # fmt: skip
    assert plain.stderr.splitlines()[0].endswith(
        ": the bound W in the traces is the μ = 0 bound V(0) + ∫ r, from no certified "
        "constant (vatc cosim --certified-bound certifies them: minutes for 7 joints)"
    )
    assert "certified λM" not in plain.stderr


def test_compare_overlays_both_laws_on_the_same_axes(tmp_path, paper, fmus):
    from vatc.cosim.runs import compare_cosim

    rrd = tmp_path / "both.rrd"
    compare_cosim(paper.replace(horizon=0.2), rrd=rrd, controller=fmus.controller,
                  plant=fmus.plant, progress=False)  # fmt: skip
    props = _properties(rrd)
    assert props["info"]["RecordingInfo:name"] == "vatc compare --cosim paper"
    assert props["run"]["traditional_law"] == "λ ≡ 0 (traditional)"
    assert props["metrics"]["variant_iae"] != props["metrics"]["traditional_iae"]
    queries = []
    for chunk in _chunks(rrd, store=lambda r: r.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewContents:query" in batch.schema.names:
            queries += batch.column("ViewContents:query").to_pylist()
    for quantity in ("error", "torque", "theta", "lyapunov"):
        assert [f"/variant/{quantity}/**", f"/traditional/{quantity}/**"] in queries, quantity


def test_spawn_without_a_display_fails_at_once(monkeypatch, fmus):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    start = time.monotonic()
    res = CliRunner().invoke(main, ["cosim", "--spawn", "--no-progress"])
    assert time.monotonic() - start < 5.0  # before any build or run (was ~21 s and exit 0)
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert lines == [
        "vatc: error: --spawn: expected a display for the rerun viewer ($DISPLAY or "
        "$WAYLAND_DISPLAY; else use --rrd), got 'none set'"
    ]


def test_the_viewer_vatc_starts_listens_on_loopback_only():
    from vatc.cosim.traces import viewer_command

    cmd = viewer_command(9876)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    assert cmd[cmd.index("--port") + 1] == "9876"
