"""Real-time factor of PkmFlex.fmu through fmpy.simulate_fmu (best of --repeat runs):
the DefaultExperiment as fmpy runs it by default (0 to 0.05 s; fmpy widens the output
interval to 8e-5 s so as to record at most 1000 points) and with the DefaultExperiment's
step 1e-5 s and 1e-4 s and the paper's impulse on F_tool, for solver.method = radau,
linearized and auto.

usage: python tests/fmpy/bench_fmpy.py [--repeat N] [--fmu PATH] (default
target/fmu/PkmFlex.fmu; another build, e.g. of an earlier commit, for a side-by-side run)
"""
import argparse
import time

import fmpy
import numpy as np

from pkmfmu import INPUTS, TOOL_DR, impulse_signal, require_fmu


def best(run, repeat):
    walls = []
    for _ in range(repeat):
        start = time.perf_counter()
        r = run()
        walls.append(time.perf_counter() - start)
    return min(walls), r


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fmu", default=None, help="the FMU (default target/fmu/PkmFlex.fmu)")
    args = ap.parse_args()
    fmu = args.fmu or str(require_fmu())
    def impulse(method, h):
        return lambda: fmpy.simulate_fmu(fmu, input=impulse_signal(), output_interval=h,
                                         output=TOOL_DR,
                                         start_values={"solver.method": method})
    cases = [
        ("default experiment, fmpy defaults (step 8e-5 s, no input)",
         lambda: fmpy.simulate_fmu(fmu, output=TOOL_DR)),
    ]
    for method, name in [(1, "radau"), (2, "linearized"), (3, "auto")]:
        for h in (1e-5, 1e-4):
            cases.append((f"{name}: impulse on F_tool, step {h:g} s", impulse(method, h)))
    # A longer run from an FMU extracted once: fmpy's per-step cost, not its set-up.
    unzipped = fmpy.extract(fmu)
    def milling(method, stop=1.0, h=1e-4):
        t = np.arange(0.0, stop + h / 2, h)
        s = 0.5 * (1.0 - np.cos(2 * np.pi * 400.0 * t))
        sig = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in INPUTS])
        sig["time"] = t
        for k, a in zip((1, 2, 3), (5.0, 3.0, 2.0)):
            sig[f"F_tool[{k}]"] = a * s
        return lambda: fmpy.simulate_fmu(unzipped, input=sig, output_interval=h, stop_time=stop,
                                         output=TOOL_DR, start_values={"solver.method": method})
    for method, name in [(1, "radau"), (2, "linearized"), (3, "auto")]:
        cases.append((f"{name}: 1 s milling-like F_tool (400 Hz), step 1e-4 s, extracted FMU",
                      milling(method)))
    for label, run in cases:
        try:
            wall, r = best(run, args.repeat)
        except fmpy.fmi1.FMICallException as e:
            # An FMU of an earlier commit may not have every method (auto came in issue 10).
            print(f"{label}: refused by this FMU ({e})")
            continue
        simulated = r["time"][-1] - r["time"][0]
        print(f"{label}: {len(r) - 1} communication steps, {wall:.3f} s wall for "
              f"{simulated:g} s simulated: real-time factor {simulated / wall:.3f} "
              f"(best of {args.repeat})")


if __name__ == "__main__":
    main()
