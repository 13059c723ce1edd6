"""Per-step cost of PkmFlex.fmu driven by fmpy's low-level API (FMU2Slave) in a tight
loop: fmi2SetReal(F_tool) + fmi2DoStep + fmi2GetReal(tool.dr) per communication step of
1e-4 s for 1 s of a milling-like load (400 Hz), for solver.method = radau and linearized.

usage: python tests/fmpy/bench_fmpy_loop.py
"""
import time, sys
sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import numpy as np
import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from pkmfmu import require_fmu
fmu = str(require_fmu())
unz = fmpy.extract(fmu)
md = read_model_description(unz)
vr = {v.name: v.valueReference for v in md.modelVariables}
for method in (1, 2):
    s = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier="PkmFlex", instanceName="x")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([vr["solver.method"]], [method])
    s.exitInitializationMode()
    tool = [vr[f"F_tool[{i}]"] for i in (1, 2, 3)]
    dr = [vr[f"tool.dr[{i}]"] for i in (1, 2, 3)]
    h = 1e-4; n = 10000
    w = 2 * np.pi * 400.0
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        sv = 0.5 * (1 - np.cos(w * t))
        s.setReal(tool, [5 * sv, 3 * sv, 2 * sv])
        s.doStep(t, (k + 1) * h - t)
        s.getReal(dr)
    wall = time.perf_counter() - t0
    print(f"{'radau' if method == 1 else 'linearized'}: {n} steps in {wall:.3f} s: {wall/n*1e6:.1f} us/step, real-time factor {n*h/wall:.2f}")
    s.terminate(); s.freeInstance()
