"""Runs the paper's impulse through an FMU with fmpy.simulate_fmu (communication step
1e-5 s to STOP) and writes every output at every point with full precision.

usage: python tests/fmpy/fmpy_impulse.py FMU STOP OUT.csv   (used by tests/fmu_import.rs)
"""
import sys

import fmpy
import numpy as np

from pkmfmu import impulse_signal


def main():
    fmu, stop, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    md = fmpy.read_model_description(fmu)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    r = fmpy.simulate_fmu(fmu, stop_time=stop, input=impulse_signal(stop=stop),
                          output_interval=1e-5, output=outputs)
    with open(out, "w") as f:
        f.write(",".join(["time"] + outputs) + "\n")
        for row in r:
            f.write(",".join(repr(float(x)) for x in row) + "\n")


if __name__ == "__main__":
    main()
