"""Regenerate the tables and figures of docs/reproduction.md from `vatc compare --json`.

Every number comes from the command line itself (run in-process through click's runner),
so the tables are exactly what a user gets from the commands listed beside them:

1. ``paper`` and ``paper-literal``: the comparison table and Fig. 2 / Fig. 3 PNGs
   (docs/figures/);
2. the grid over what the paper leaves open: A ∈ {0.5, 1} rad, ω ∈ {1, 2π} rad/s, the arm
   hanging / upright (scenario files written from ``paper.toml`` into --grid-dir);
3. the robustness study of Remark 2 on the 30 s ``study-*`` scenarios: a torque disturbance,
   q̇ measurement noise, a 10% error in m1; variant vs traditional vs σ-modification.

    python scripts/reproduce.py            # rewrite the tables in the doc
    python scripts/reproduce.py --dry-run  # print them only

The doc's tables sit between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` markers;
the prose around them is not touched.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shlex
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

from vatc.cli import main as vatc_main
from vatc.outputs import write_text
from vatc.scenarios import scenario_text

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "reproduction.md"
FIGURES = ROOT / "docs" / "figures"
SIGMA = 0.1  # σ of the σ-modification runs (see docs/reproduction.md for why)
GRID_HORIZON = 30.0  # s, the grid's horizon: long enough to see late divergences
NOISE = (0.05, 0.5)  # rad/s, std of the q̇ measurement noise, seed 0


def compare(*args: str) -> dict:
    """``vatc compare ARGS --json``, parsed; exit code 1 (a divergence) is reported, not fatal."""
    argv = ["compare", *args, "--json"]
    result = CliRunner().invoke(vatc_main, argv)
    if result.exit_code not in (0, 1):
        sys.exit(f"vatc {shlex.join(argv)} failed ({result.exit_code}): {result.output}")
    print(f"  vatc {shlex.join(argv)}", file=sys.stderr)
    runs = json.loads(result.stdout)["runs"]  # the one JSON shape: runs by label
    return {
        label: {**run["metrics"], "max_speed": run["max_speed"], "diverged_at": run["diverged_at"]}
        for label, run in runs.items()
    }


def fmt(x, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and (abs(x) >= 1e4 or (x != 0 and abs(x) < 1e-3)):
        return f"{x:.2e}"
    return f"{x:.{digits}g}"


def settle(x) -> str:
    return "not settled" if x is None else f"{x:.3f}"


def paper_table(name: str) -> str:
    data = compare(name, "--plot", str(FIGURES))
    rows = [
        ("IAE ∫‖q̃‖dt [rad·s]", "iae", fmt),
        ("ISE ∫‖q̃‖²dt [rad²·s]", "ise", fmt),
        ("max ‖q̃‖ [rad]", "max_error", fmt),
        ("settling time ‖q̃‖ < 0.01 rad [s]", "settling_time", settle),
        ("final ‖q̃‖ [rad]", "final_error", fmt),
        ("settling time θ̂ within 1% of θ [s]", "theta_settling_time", settle),
        ("max \\|θ̂ − θ\\| [kg]", "max_theta_error", fmt),
        ("max ‖q̇‖ [rad/s]", "max_speed", fmt),
    ]
    out = [
        f"`vatc compare {name}` (figures: `--plot docs/figures`)",
        "",
        "| metric | variant λ = 20 e^(−t) | traditional λ ≡ 0 |",
        "|---|---:|---:|",
    ]
    for label, key, f in rows:
        out.append(f"| {label} | {f(data['variant'][key])} | {f(data['traditional'][key])} |")
    return "\n".join(out)


def grid_file(folder: Path, amplitude: float, omega: float, gravity: str) -> Path:
    text = scenario_text("paper")[1]
    w = "2pi" if math.isclose(omega, 2 * math.pi) else f"{omega:g}"
    name = f"grid-A{amplitude:g}-w{w}-{gravity}"
    subs = {
        r"(?m)^horizon = 10.0 ": f"horizon = {GRID_HORIZON!r} ",
        r"(?m)^amplitude = .*$": f"amplitude = {amplitude!r}",
        r"(?m)^omega = .*$": f"omega = {omega!r}",
        r'(?m)^gravity_direction = "hanging"': f'gravity_direction = "{gravity}"',
    }
    for pattern, value in subs.items():
        text, count = re.subn(pattern, value, text)
        assert count == 1, pattern
    path = folder / f"{name}.toml"  # the scenario is named after its file
    write_text(path, text)
    return path


def outcome(m: dict) -> str:
    """Settling time, or where the run diverged."""
    if m["diverged_at"] is not None:
        return f"diverged at {m['diverged_at']:.2f}"
    return settle(m["settling_time"])


def verdict(v: dict, t: dict) -> str:
    """Is the variant's transient better? IAE and settling time of ‖q̃‖, both."""
    if v["diverged_at"] is not None or t["diverged_at"] is not None:
        both = v["diverged_at"] is not None and t["diverged_at"] is not None  # 0.0 counts
        return "both diverge" if both else "one diverges"
    if v["settling_time"] is None and t["settling_time"] is None:
        settle_better = None
    elif v["settling_time"] is None or t["settling_time"] is None:
        settle_better = t["settling_time"] is None
    else:
        settle_better = v["settling_time"] < t["settling_time"]
    iae_better = v["iae"] < t["iae"]
    if settle_better is None:
        return "neither converges" + (
            "; variant lower IAE" if iae_better else "; variant higher IAE"
        )
    if iae_better and settle_better:
        return "variant better"
    if not iae_better and not settle_better:
        return "traditional better"
    return "mixed"


def grid_table(folder: Path) -> str:
    out = [
        "| gravity | A [rad] | ω [rad/s] | IAE var / trad "
        "| settling (or divergence) var / trad [s] "
        "| final ‖q̃‖ var / trad [rad] | θ̂ settling var / trad [s] | max ‖q̇‖ var / trad "
        "| transient |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for gravity in ("hanging", "upright"):
        for amplitude in (0.5, 1.0):
            for omega in (1.0, 2 * math.pi):
                data = compare(str(grid_file(folder, amplitude, omega, gravity)))
                v, t = data["variant"], data["traditional"]
                w = "2π" if math.isclose(omega, 2 * math.pi) else f"{omega:g}"
                out.append(
                    f"| {gravity} | {amplitude:g} | {w} "
                    f"| {fmt(v['iae'])} / {fmt(t['iae'])} "
                    f"| {outcome(v)} / {outcome(t)} "
                    f"| {fmt(v['final_error'])} / {fmt(t['final_error'])} "
                    f"| {settle(v['theta_settling_time'])} / {settle(t['theta_settling_time'])} "
                    f"| {fmt(v['max_speed'])} / {fmt(t['max_speed'])} "
                    f"| {verdict(v, t)} |"
                )
    return "\n".join(out)


def robustness_table() -> str:
    cases = [
        ("none (baseline)", ["study-long"]),
        ("torque disturbance (10, 10) sin 3t N·m", ["study-disturbance"]),
        *[(f"q̇ noise, std {s:g} rad/s", ["study-long", "--dq-noise", f"{s:g}"]) for s in NOISE],
        ("true m1 = 1.1 kg (model: 1 kg)", ["study-m1-error"]),
    ]
    out = [
        "| deviation | law | IAE [rad·s] | settling [s] | RMS ‖q̃‖, last 6 s [rad] "
        "| max \\|θ̂ − θ\\|, last 6 s [kg] | max \\|θ̂ − θ\\| [kg] | max ‖q̇‖ [rad/s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    commands = []
    for label, args in cases:
        data = compare(*args, "--sigma", f"{SIGMA:g}")
        commands.append(f"vatc compare {shlex.join(args)} --sigma {SIGMA:g}")
        for law, name in (
            ("variant", "variant"),
            ("traditional", "traditional"),
            ("sigma", f"σ-mod σ = {SIGMA:g}"),
        ):
            m = data[law]
            out.append(
                f"| {label} | {name} | {fmt(m['iae'])} | {settle(m['settling_time'])} "
                f"| {fmt(m['tail_rms_error'])} | {fmt(m['tail_max_theta_error'])} "
                f"| {fmt(m['max_theta_error'])} | {fmt(m['max_speed'])} |"
            )
    out += ["", "Commands:", "", "```sh", *commands, "```"]
    return "\n".join(out)


def replace_table(doc: str, name: str, table: str) -> str:
    pattern = re.compile(rf"(<!-- table:{name} -->\n)(?:.*?\n)?(<!-- /table:{name} -->)", re.S)
    if not pattern.search(doc):
        raise SystemExit(f"{DOC}: no <!-- table:{name} --> … <!-- /table:{name} --> markers")
    return pattern.sub(lambda m: m.group(1) + table + "\n" + m.group(2), doc)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dry-run", action="store_true", help="print the tables only")
    parser.add_argument("--grid-dir", help="keep the grid's scenario files in this folder")
    args = parser.parse_args()
    FIGURES.mkdir(parents=True, exist_ok=True)
    tables = {}
    print("paper and paper-literal", file=sys.stderr)
    tables["paper"] = paper_table("paper")
    tables["paper-literal"] = paper_table("paper-literal")
    print("grid", file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.grid_dir or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        tables["grid"] = grid_table(folder)
    print("robustness", file=sys.stderr)
    tables["robustness"] = robustness_table()
    for name, table in tables.items():
        print(f"\n## {name}\n\n{table}")
    if not args.dry_run:
        doc = DOC.read_text(encoding="utf-8")
        for name, table in tables.items():
            doc = replace_table(doc, name, table)
        write_text(DOC, doc)
        print(f"\nupdated {DOC}", file=sys.stderr)


if __name__ == "__main__":
    main()
