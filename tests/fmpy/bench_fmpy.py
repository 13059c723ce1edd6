"""Real-time factor of PkmFlex.fmu through fmpy.simulate_fmu (best of --repeat runs):
the DefaultExperiment as fmpy runs it by default (0 to 0.05 s; fmpy widens the output
interval to 8e-5 s so as to record at most 1000 points) and with the DefaultExperiment's
step 1e-5 s and the paper's impulse on F_tool.

usage: python tests/fmpy/bench_fmpy.py [--repeat N]
"""
import argparse
import time

import fmpy

from pkmfmu import TOOL_DR, impulse_signal, require_fmu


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
    args = ap.parse_args()
    fmu = str(require_fmu())
    cases = [
        ("default experiment, fmpy defaults (step 8e-5 s, no input)",
         lambda: fmpy.simulate_fmu(fmu, output=TOOL_DR)),
        ("default experiment, step 1e-5 s, impulse on F_tool",
         lambda: fmpy.simulate_fmu(fmu, input=impulse_signal(), output_interval=1e-5,
                                   output=TOOL_DR)),
    ]
    for label, run in cases:
        wall, r = best(run, args.repeat)
        simulated = r["time"][-1] - r["time"][0]
        print(f"{label}: {len(r) - 1} communication steps, {wall:.3f} s wall for "
              f"{simulated:g} s simulated: real-time factor {simulated / wall:.3f} "
              f"(best of {args.repeat})")


if __name__ == "__main__":
    main()
