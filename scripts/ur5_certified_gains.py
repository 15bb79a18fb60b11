"""Print the gains and the step of the shipped ``ur5-certified`` scenario from the constants
certified today, through ``vatc verify ur5 --suggest --json`` (docs/verification.md,
"Deployable gains for the UR5").

    python scripts/ur5_certified_gains.py              # at ur5's 1 ms, else the longest step
    python scripts/ur5_certified_gains.py --step 5e-4  # at a given step
    python scripts/ur5_certified_gains.py --json FILE  # from a saved `vatc verify ... --json`
    python scripts/ur5_certified_gains.py --lambda-m-rtol 0.02   # see below

``--lambda-m-rtol R``: the constants of the cache (run ``vatc verify ur5`` once), with λm{M}
certified again by the verified PD search at rtol R and no time limit when the cached bound
is not positive (today's default rtol 0.01 stops at its budget; R = 0.02 converges in a few
minutes), then the same synthesis (``synthesis.deployable``) in this process.

The gains are a function of the certified constants only (``synthesis.deployable``): rerun
this after the constants change (the constants cache makes the second verify quick) and
paste the printed ``step`` and ``[gains]`` lines into src/vatc/scenarios/ur5-certified.toml.
When no gains pass at the step, it says which constraints clash and reruns at the longest
step with room (10 %) that divides the horizon, from 1, 2, 2.5 and 5 times a power of ten.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

ROOM = 0.9  # as synthesis.ROOM: the step at most 90 % of the longest one
NICE = (1.0, 2.0, 2.5, 5.0)


def verify_json(step: float | None) -> dict:
    """``vatc verify ur5 --suggest --json`` (no reference run: the synthesis needs none)."""
    cmd = [sys.executable, "-m", "vatc", "verify", "ur5", "--suggest", "--json", "--no-run"]
    cmd += ["-q", "--samples", "100"] + ([] if step is None else ["--step", repr(step)])
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode not in (0, 1, 3):
        sys.exit(f"{' '.join(cmd)}: exit {out.returncode}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def nice_step(h_max: float, horizon: float) -> float:
    """The longest 1/2/2.5/5·10^k step ≤ ROOM·h_max that divides the horizon."""
    exp = math.floor(math.log10(ROOM * h_max))
    for k in (exp, exp - 1, exp - 2):
        for m in sorted(NICE, reverse=True):
            h = float(f"{m}e{k}")
            n = horizon / h
            if h <= ROOM * h_max and abs(n - round(n)) < 1e-9 * n:
                return h
    raise SystemExit(f"no 1/2/2.5/5 step below {ROOM * h_max:g} s divides {horizon:g} s")


@functools.cache
def _constants(rtol: float):  # noqa: ANN202 (vatc's Constants, imported when called)
    """The cached constants of ur5, λm certified again at ``rtol`` if not positive (once)."""
    import dataclasses

    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification import constants as k
    from vatc.verification.cache import cached_constants

    sc = load_scenario("ur5")
    consts = cached_constants(sc)
    if consts is None:
        sys.exit("no cached constants for ur5: run `vatc verify ur5` first")
    if not consts.lambda_m.certified > 0:
        model = model_of(sc.model)
        lam = k.certify_matrix(
            k.matrix_objectives(model)["lambda_m"],
            k.objectives(model)["lambda_m"],
            rtol=rtol,
            budget=10**7,
            deadline=None,
            trig=k.mass_polynomial(model),
        )
        consts = dataclasses.replace(consts, lambda_m=lam)
    print(f"# λm{{M}} ≥ {consts.lambda_m.certified:.7g} (certified)")
    return consts


def direct_json(step: float | None, rtol: float) -> dict:
    """The ``suggestion.deployable`` document of ``verify_json``, computed in this process
    (:func:`_constants`, then ``synthesis.deployable``)."""
    from vatc.scenarios import load_scenario
    from vatc.verification.synthesis import deployable

    sc = load_scenario("ur5")
    h = sc.step if step is None else step
    dep = deployable(_constants(rtol), sc.gamma_bar, h, sc.alpha)
    return {"suggestion": {"deployable": dep.to_json()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, help="the controller's step in s [ur5's]")
    ap.add_argument("--json", type=Path, help="a saved `vatc verify ur5 --suggest --json`")
    ap.add_argument("--lambda-m-rtol", type=float, help="λm again at this rtol (see above)")
    args = ap.parse_args()
    if args.lambda_m_rtol is not None:

        def run(step: float | None) -> dict:
            return direct_json(step, args.lambda_m_rtol)
    else:
        run = verify_json
    doc = json.loads(args.json.read_text()) if args.json else run(args.step)
    dep = doc["suggestion"]["deployable"]
    if dep is None or dep["note"]:
        sys.exit(f"no synthesis: {dep and dep['note']}")
    if not dep["found"]:
        print(f"# no gains at h = {dep['step']:g} s:")
        for line in dep["conflict_text"]:
            print(f"#   {line}")
        h_max = dep["longest_step"]["max_stable_step"]
        if args.json:
            sys.exit(f"# longest step with gains: {h_max:g} s; rerun with --step below it")
        from vatc.scenarios import load_scenario

        step = nice_step(h_max, load_scenario("ur5").horizon)
        print(f"# longest step with gains {h_max:g} s: rerun at {step:g} s")
        dep = run(step)["suggestion"]["deployable"]
        if not dep["found"]:
            sys.exit("# none at that step either: " + "; ".join(dep["conflict_text"]))
    g = dep["gains"]
    print(f"step = {dep['step']!r}")
    print("[gains]")
    print(f"kp = {g['kp']!r}")
    print(f"kv = {g['kv']!r}")
    print(f"alpha = {g['alpha']!r}")
    print(f"# stable sampled up to {g['max_stable_step']:g} s (kv < 2λm/h, kp < 2kv/h)")


if __name__ == "__main__":
    main()
