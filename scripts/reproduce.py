"""Regenerate the tables and figures of docs/reproduction.md through the sweep machinery.

Every table comes from the rows of a shipped sweep spec run on a Dask LocalCluster on
127.0.0.1 (``vatc sweep SPEC`` runs the same), one point per case, each point the same run
as the ``vatc compare ... --json`` command named beside its table:

1. ``reproduction-paper``: ``paper`` and ``paper-literal`` (the arm hanging / upright); the
   Fig. 2 / Fig. 3 PNGs (time series of one run) come from ``vatc compare NAME --plot``;
2. ``reproduction-grid``: the grid over what the paper leaves open, A ∈ {0.5, 1} rad,
   ω ∈ {1, 2π} rad/s, the arm hanging / upright, 30 s; its heatmap (``vatc sweep report``)
   goes to docs/figures/reproduction-grid-heatmap.png;
3. ``reproduction-robustness``: the robustness study of Remark 2 on the 30 s ``study-long``
   scenario with one deviation each: a torque disturbance, q̇ measurement noise, a 10% error
   in m1; variant vs traditional vs σ-modification.

    python scripts/reproduce.py                # rewrite the tables in the doc
    python scripts/reproduce.py --dry-run      # print them only
    python scripts/reproduce.py --out DIR      # keep the sweeps' result folders in DIR

The doc's tables sit between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->`` markers;
the prose around them is not touched.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

from vatc.cli import main as vatc_main

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "reproduction.md"
FIGURES = ROOT / "docs" / "figures"
WORKERS = 2
PAPER_CASES = {"hanging": "paper", "upright": "paper-literal"}  # reproduction-paper's points


def run_specs(names: list[str], out: Path, workers: int = WORKERS) -> dict[str, list[dict]]:
    """Run the shipped sweep specs ``names`` on one LocalCluster; their rows, by spec."""
    from dask.distributed import Client, LocalCluster

    from vatc.sweep.driver import run_sweep
    from vatc.sweep.results import read_results
    from vatc.sweep.spec import load_spec

    out_rows = {}
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        for name in names:
            spec = load_spec(name)
            summary = run_sweep(spec, out / name, client=client, resume=True)
            print(
                f"  vatc sweep {name}: {summary.ran} points in {summary.seconds:.1f} s",
                file=sys.stderr,
            )
            out_rows[name] = read_results(out / name).to_pylist()
    return out_rows


def law(row: dict, name: str) -> dict:
    """The metrics of one law of a compare row (``variant.iae`` -> ``iae``)."""
    prefix = f"{name}."
    return {k[len(prefix) :]: v for k, v in row.items() if k.startswith(prefix)}


def figures(name: str) -> None:
    """Fig. 2 / Fig. 3 of one run: ``vatc compare NAME --plot docs/figures``."""
    argv = ["compare", name, "--plot", str(FIGURES)]
    result = CliRunner().invoke(vatc_main, argv)
    if result.exit_code not in (0, 1):
        sys.exit(f"vatc {shlex.join(argv)} failed ({result.exit_code}): {result.output}")
    print(f"  vatc {shlex.join(argv)}", file=sys.stderr)


def fmt(x, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and (abs(x) >= 1e4 or (x != 0 and abs(x) < 1e-3)):
        return f"{x:.2e}"
    return f"{x:.{digits}g}"


def settle(x) -> str:
    return "not settled" if x is None else f"{x:.3f}"


def paper_table(name: str, row: dict) -> str:
    """Section 1 or 2: one scenario, both laws, every metric."""
    data = {key: law(row, key) for key in ("variant", "traditional")}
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


def grid_table(rows: list[dict]) -> str:
    """Section 3: one line per point of ``reproduction-grid``."""
    out = [
        "| gravity | A [rad] | ω [rad/s] | IAE var / trad "
        "| settling (or divergence) var / trad [s] "
        "| final ‖q̃‖ var / trad [rad] | θ̂ settling var / trad [s] | max ‖q̇‖ var / trad "
        "| transient |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in rows:
        v, t = law(row, "variant"), law(row, "traditional")
        omega = row["trajectory.omega"]
        w = "2π" if math.isclose(omega, 2 * math.pi) else f"{omega:g}"
        out.append(
            f"| {row['model.gravity_direction']} | {row['trajectory.amplitude']:g} | {w} "
            f"| {fmt(v['iae'])} / {fmt(t['iae'])} "
            f"| {outcome(v)} / {outcome(t)} "
            f"| {fmt(v['final_error'])} / {fmt(t['final_error'])} "
            f"| {settle(v['theta_settling_time'])} / {settle(t['theta_settling_time'])} "
            f"| {fmt(v['max_speed'])} / {fmt(t['max_speed'])} "
            f"| {verdict(v, t)} |"
        )
    return "\n".join(out)


ROBUSTNESS_COMMANDS = [  # the commands each case of reproduction-robustness runs
    "vatc compare study-long --sigma 0.1",
    "vatc compare study-disturbance --sigma 0.1",
    "vatc compare study-long --dq-noise 0.05 --sigma 0.1",
    "vatc compare study-long --dq-noise 0.5 --sigma 0.1",
    "vatc compare study-m1-error --sigma 0.1",
]


def robustness_table(rows: list[dict]) -> str:
    """Section 4: three laws per case of ``reproduction-robustness``."""
    out = [
        "| deviation | law | IAE [rad·s] | settling [s] | RMS ‖q̃‖, last 6 s [rad] "
        "| max \\|θ̂ − θ\\|, last 6 s [kg] | max \\|θ̂ − θ\\| [kg] | max ‖q̇‖ [rad/s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        for key, name in (
            ("variant", "variant"),
            ("traditional", "traditional"),
            ("sigma", "σ-mod σ = 0.1"),
        ):
            m = law(row, key)
            out.append(
                f"| {row['deviation']} | {name} | {fmt(m['iae'])} | {settle(m['settling_time'])} "
                f"| {fmt(m['tail_rms_error'])} | {fmt(m['tail_max_theta_error'])} "
                f"| {fmt(m['max_theta_error'])} | {fmt(m['max_speed'])} |"
            )
    out += ["", "Commands:", "", "```sh", *ROBUSTNESS_COMMANDS, "```"]
    return "\n".join(out)


def tables(rows: dict[str, list[dict]]) -> dict[str, str]:
    """Every table of the doc from the rows of the three specs."""
    paper = {r["model.gravity_direction"]: r for r in rows["reproduction-paper"]}
    return {
        "paper": paper_table("paper", paper["hanging"]),
        "paper-literal": paper_table("paper-literal", paper["upright"]),
        "grid": grid_table(rows["reproduction-grid"]),
        "robustness": robustness_table(rows["reproduction-robustness"]),
    }


def replace_table(doc: str, name: str, table: str) -> str:
    pattern = re.compile(rf"(<!-- table:{name} -->\n)(?:.*?\n)?(<!-- /table:{name} -->)", re.S)
    if not pattern.search(doc):
        raise SystemExit(f"{DOC}: no <!-- table:{name} --> … <!-- /table:{name} --> markers")
    return pattern.sub(lambda m: m.group(1) + table + "\n" + m.group(2), doc)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dry-run", action="store_true", help="print the tables only")
    parser.add_argument("--out", help="keep the sweeps' result folders in this folder")
    parser.add_argument("--workers", type=int, default=WORKERS)
    args = parser.parse_args()
    FIGURES.mkdir(parents=True, exist_ok=True)
    specs = ["reproduction-paper", "reproduction-grid", "reproduction-robustness"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        print("sweeps", file=sys.stderr)
        rows = run_specs(specs, out, args.workers)
        made = tables(rows)
        if not args.dry_run:
            from vatc.sweep.report import write_report

            print("figures", file=sys.stderr)
            for name in PAPER_CASES.values():
                figures(name)
            for path in write_report(out / "reproduction-grid"):
                if path.suffix == ".png":
                    shutil.copyfile(path, FIGURES / path.name)
                    print(f"  {FIGURES / path.name}", file=sys.stderr)
    for name, table in made.items():
        print(f"\n## {name}\n\n{table}")
    if not args.dry_run:
        doc = DOC.read_text(encoding="utf-8")
        for name, table in made.items():
            doc = replace_table(doc, name, table)
        tmp_doc = DOC.with_suffix(".md.tmp")
        tmp_doc.write_text(doc, encoding="utf-8")
        tmp_doc.replace(DOC)
        print(f"\nupdated {DOC}", file=sys.stderr)


if __name__ == "__main__":
    main()
