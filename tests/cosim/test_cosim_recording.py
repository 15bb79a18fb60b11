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
    label = _properties(rrd)["run"]["bound"]
    assert label.startswith("μ = 0 bound V(0) + ∫ r (no constants")
    # V and W on a log scale beside the arm (V falls from 762 by decades), same rows
    tl, log_v = _scalars(rrd, "/lyapunov_log/log10_V")
    tlw, log_w = _scalars(rrd, "/lyapunov_log/log10_W")
    np.testing.assert_allclose(tl, tv, atol=1e-12)
    np.testing.assert_allclose(tlw, tv, atol=1e-12)
    np.testing.assert_allclose(10.0**log_v, v, rtol=1e-12)
    np.testing.assert_allclose(10.0**log_w, closed, rtol=1e-7)
    assert log_v[0] == pytest.approx(math.log10(762.0), abs=1e-3)  # V(0) = 762 (the paper)
    # the W legends say which W (BoundTerms.label), in both panels
    assert _legend(rrd, "/lyapunov/bound") == f"W: {label}"
    assert _legend(rrd, "/lyapunov_log/log10_W") == f"log₁₀ W: {label}"


def _legend(path, entity: str) -> str:
    for chunk in _chunks(path):
        if chunk.entity_path == entity and chunk.is_static:
            return chunk.to_record_batch().column("SeriesLines:names").to_pylist()[0][0]
    raise AssertionError(f"no legend for {entity}")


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


def test_compare_cosim_takes_the_certified_bound_as_cosim_does(tmp_path, short_toml, monkeypatch):
    """vatc compare --cosim --certified-bound: the same path as vatc cosim's (the constants
    certified once for both laws, a line each, and the recording says which W); without
    --cosim, exit 2."""
    from vatc.verification import cache

    # none from an earlier test of this process (the disk layer is off in the tests)
    monkeypatch.setattr(cache, "_MEMORY", type(cache._MEMORY)())
    rrd = tmp_path / "both.rrd"
    res = CliRunner().invoke(
        main, ["compare", str(short_toml), "--cosim", "--rrd", str(rrd), "--certified-bound",
               "--progress"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    lines = res.stderr.splitlines()
    assert "certifying the verification constants for the bound W" in lines[0], lines
    assert sum("certified λM{M} = 20.52" in line for line in lines) == 1, lines  # once
    label = "certified constants; λ1, λ2 > 0 fail: the μ = 0 bound V(0) + ∫ r"
    assert _properties(rrd)["run"]["bound"] == label
    assert _legend(rrd, "/traditional/lyapunov/bound") == f"traditional W: {label}"
    bad = CliRunner().invoke(main, ["compare", str(short_toml), "--certified-bound"])
    assert bad.exit_code == 2
    assert bad.stderr.strip() == (
        "vatc: error: --certified-bound: expected to be used with --cosim"
    )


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


def _blueprint_views(path) -> list[tuple[str, str, list[str]]]:
    """(class, origin, contents queries with $origin filled in) of every view in the blueprint."""
    fields: dict[str, dict] = {}
    for chunk in _chunks(path, store=lambda r: r.blueprints()[0]):
        view = chunk.entity_path.removesuffix("/ViewContents")
        batch = chunk.to_record_batch()
        for name in ("ViewBlueprint:class_identifier", "ViewBlueprint:space_origin",
                     "ViewContents:query"):  # fmt: skip
            if name in batch.schema.names:
                fields.setdefault(view, {})[name] = batch.column(name).to_pylist()[-1]
    views = []
    for f in fields.values():
        if "ViewBlueprint:class_identifier" in f:
            origin = f["ViewBlueprint:space_origin"][0]
            queries = [q.replace("$origin", origin) for q in f.get("ViewContents:query", [])]
            views.append((f["ViewBlueprint:class_identifier"][0], origin, queries))
    return views


def _view_names(path) -> dict[str, str]:
    """origin -> display name of every time-series view of the blueprint."""
    names: dict[str, dict] = {}
    for chunk in _chunks(path, store=lambda r: r.blueprints()[0]):
        batch = chunk.to_record_batch()
        for field in ("ViewBlueprint:space_origin", "ViewBlueprint:display_name",
                      "ViewBlueprint:class_identifier"):  # fmt: skip
            if field in batch.schema.names:
                names.setdefault(chunk.entity_path, {})[field] = batch.column(field).to_pylist()[-1]
    return {
        f["ViewBlueprint:space_origin"][0]: f["ViewBlueprint:display_name"][0]
        for f in names.values()
        if f.get("ViewBlueprint:class_identifier") == ["TimeSeries"]
        and "ViewBlueprint:display_name" in f
    }


def test_compare_panels_name_their_run_briefly_and_say_lambda_is_zero(compared):
    """Compare's columns are half as wide: short titles after the run's label; the
    traditional run's λ panel says λ ≡ 0 (a flat zero line otherwise)."""
    names = _view_names(compared)
    assert names["/traditional/lambda"] == "traditional: λ ≡ 0"
    assert names["/variant/lambda"] == "variant: λ(t)"
    assert names["/traditional/error"] == "traditional: q̃ (rad)"
    assert max(len(n) for o, n in names.items() if o != "/") <= len("traditional: q1 vs q_d1 (rad)")


def test_the_arm_view_fits_the_reference_poses(paper):
    """The 2D view's bounds hold every pose q_d(t) and q0 with a margin, and are far smaller
    than the reach's square (the arm was a fifth of its panel)."""
    from vatc.cosim.traces import arm_points, view_bounds
    from vatc.model import model_of

    model = model_of(paper.model)
    (x0, x1), (y0, y1) = view_bounds(model, paper.trajectory, paper.horizon, paper.q0)
    t = np.linspace(0.0, paper.horizon, 1001)
    q = np.array([paper.trajectory.evaluate(tk)[0] for tk in t] + [paper.q0])
    pts = arm_points(model, q).reshape(-1, 2)
    margin = 0.1 * 2.0 - 1e-9  # a tenth of the reach (l1 + l2 = 2 m)
    assert (pts[:, 0] >= x0 + margin).all() and (pts[:, 0] <= x1 - margin).all()
    assert (pts[:, 1] >= y0 + margin).all() and (pts[:, 1] <= y1 - margin).all()
    assert (x1 - x0) * (y1 - y0) < 0.5 * (2 * 1.15 * 2.0) ** 2


def _shown(path: str, views, kinds: tuple[str, ...], per_run: bool = True) -> bool:
    """Whether a view of one of ``kinds`` shows ``path`` (``per_run``: not the overlays at /)."""
    for kind, origin, queries in views:
        if kind not in kinds or (per_run and origin == "/"):
            continue
        for query in queries:
            base = query.removesuffix("/**").rstrip("/")
            if path == base or path.startswith(base + "/") or (query == "/**"):
                return True
    return False


@pytest.fixture(scope="module")
def compared(tmp_path_factory, paper, fmus):
    from vatc.cosim.runs import compare_cosim

    rrd = tmp_path_factory.mktemp("compared") / "both.rrd"
    compare_cosim(paper.replace(horizon=0.2), rrd=rrd, controller=fmus.controller,
                  plant=fmus.plant, progress=False)  # fmt: skip
    return rrd


@pytest.mark.parametrize("which", ["one run", "both laws"])
def test_every_series_sent_is_styled_and_shown_as_the_schema_lists_it(
    which, recorded, compared, paper
):
    """The schema is the one source: what is sent, what is styled and what the blueprint shows
    are the same entities, read back from a real .rrd, and they are the schema's table."""
    from vatc.cosim.traces.schema import ARM, run_series

    rrd, prefixes = (
        (recorded[1], [""]) if which == "one run" else (compared, ["variant", "traditional"])
    )
    sent, styles, drawn = set(), {}, set()
    for chunk in _chunks(rrd):
        names = chunk.to_record_batch().schema.names
        if chunk.is_static and "SeriesLines:names" in names:
            styles[chunk.entity_path] = chunk.to_record_batch().to_pylist()[0]
        elif not chunk.is_static and "Scalars:scalars" in names:
            sent.add(chunk.entity_path)
        elif not chunk.is_static and chunk.entity_path.split("/")[-2] == ARM:
            drawn.add(chunk.entity_path)
    table = {
        s.path(p) for p in prefixes for s in run_series(2, paper.model.unknown, paper.gamma_bar)
    }
    assert sent == set(styles) == table and len(table) == len(prefixes) * 20
    views = _blueprint_views(rrd)
    assert [p for p in sent if not _shown(p, views, ("TimeSeries",))] == []
    assert drawn == {f"{'/' + p if p else ''}/arm/{part}" for p in prefixes
                     for part in ("links", "reference")}  # fmt: skip
    assert [p for p in drawn if not _shown(p, views, ("2D",))] == []
    # why a run stopped: a text-log view per run (issue 22: it was in none)
    events = [f"{'/' + p if p else ''}/events" for p in prefixes]
    assert [p for p in events if not _shown(p, views, ("TextLog",))] == []
    # legends and colours from the table: the second run's palette shifted by three entries
    last = prefixes[-1]
    tag = f"{last} " if last else ""
    style = styles[f"{'/' + last if last else ''}/error/e1"]
    assert style["SeriesLines:names"] == [f"{tag}q̃1"]
    expected = (214, 39, 40) if len(prefixes) == 2 else (31, 119, 180)
    rgba = style["SeriesLines:colors"][0]
    assert ((rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255) == expected
    assert styles[f"{'/' + last if last else ''}/speed/gamma_bar"]["SeriesLines:names"] == [
        "γ̄ (A2)"
    ]


def test_the_bound_takes_the_cached_constants_and_never_searches(tmp_path, monkeypatch):
    """Without --certified-bound, W's terms come from the constants cache when it holds
    them (the same μ1 as a certification gives) and are the μ = 0 ones when it does not;
    neither starts a search."""
    from vatc.cosim.bound import bound_terms
    from vatc.scenarios import load_scenario
    from vatc.verification import cache, constants

    monkeypatch.setenv("VATC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("VATC_CONSTANTS_CACHE")
    monkeypatch.setattr(cache, "_MEMORY", type(cache._MEMORY)())
    scenario = load_scenario("paper-suggested")  # its gains satisfy λ1, λ2 > 0: μ1 > 0
    search = constants.compute_constants

    def refuse(*args, **kwargs):
        raise AssertionError("a search ran")

    monkeypatch.setattr(constants, "compute_constants", refuse)
    cold = bound_terms(scenario)
    assert (cold.certified, cold.mu1) == (False, 0.0)
    monkeypatch.setattr(constants, "compute_constants", search)
    certified = bound_terms(scenario, certified=True)  # searches, stores on disk
    assert certified.premises_hold and certified.mu1 > 0 and not certified.cached
    monkeypatch.setattr(cache, "_MEMORY", type(cache._MEMORY)())  # from disk, not memory
    monkeypatch.setattr(constants, "compute_constants", refuse)
    warm = bound_terms(scenario)
    assert warm.cached and warm.certified and warm.premises_hold
    assert (warm.mu1, warm.r_coeff) == (certified.mu1, certified.r_coeff)
    assert warm.label == "certified constants from the cache: the invariance bound of vatc verify"
    monkeypatch.setenv("VATC_CONSTANTS_CACHE", "off")  # the disk cache off: never looked up
    assert not bound_terms(scenario).certified


def test_cosim_says_it_took_the_cached_constants(tmp_path, short_toml, fmus, monkeypatch):
    """vatc verify stores the constants; vatc cosim --rrd then draws W from them, says so in
    its stage line and in the recording (the paper's gains: the μ = 0 W all the same)."""
    from vatc.verification import cache

    monkeypatch.setenv("VATC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("VATC_CONSTANTS_CACHE")
    monkeypatch.setattr(cache, "_MEMORY", type(cache._MEMORY)())
    fmu = ["--controller", str(fmus.controller), "--plant", str(fmus.plant), "--progress"]
    cold = tmp_path / "cold.rrd"
    res = CliRunner().invoke(main, ["cosim", str(short_toml), "--rrd", str(cold), *fmu])
    assert res.exit_code == 0, res.output
    assert _properties(cold)["run"]["bound"].startswith("μ = 0 bound V(0) + ∫ r (no constants")
    verified = CliRunner().invoke(main, ["verify", str(short_toml), "--no-run", "--samples", "200"])
    assert verified.exit_code == 1, verified.output  # the paper's gains fail; stored
    monkeypatch.setattr(cache, "_MEMORY", type(cache._MEMORY)())
    warm = tmp_path / "warm.rrd"
    res = CliRunner().invoke(main, ["cosim", str(short_toml), "--rrd", str(warm), *fmu])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines()[0].endswith(
        ": the bound W in the traces is from the certified constants in the constants cache "
        "(no search)"
    )
    assert "certified λM" not in res.stderr
    label = "certified constants from the cache; λ1, λ2 > 0 fail: the μ = 0 bound V(0) + ∫ r"
    assert _properties(warm)["run"]["bound"] == label
    assert _legend(warm, "/lyapunov/bound") == f"W: {label}"
    np.testing.assert_array_equal(
        _scalars(warm, "/lyapunov/bound")[1], _scalars(cold, "/lyapunov/bound")[1]
    )
