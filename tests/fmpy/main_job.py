"""The main job: the paper's impulse experiment (MODEL.md Sec. 6) through PkmFlex.fmu with
fmpy. Prints the FMU's calculated single-link natural frequencies and the whole-machine
natural frequencies of `pkm machine-modes`, writes the tooltip response as CSV and PNG.

usage: python tests/fmpy/main_job.py [--out DIR]   (default DIR: out/)
"""
import argparse
import pathlib
import time

import numpy as np
import fmpy

from pkmfmu import ROOT, TOOL_DR, TOOL_R, Driver, impulse_signal, pkm, require_fmu


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "out"))
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fmu = str(require_fmu())

    drv = Driver().init()
    names = ["mass_ratio"] + [f"link.f_in[{k}]" for k in range(1, 7)] + \
            [f"link.f_out[{k}]" for k in range(1, 7)]
    values = dict(zip(names, drv.get(names)))
    modes = drv.fmu.getInteger([drv.vr["modes"]])[0]
    drv.free()
    print(f"PkmFlex.fmu ({fmu}), start values: mass ratio r = {values['mass_ratio']:.6f}, "
          f"modes = {modes}")
    print("single-link natural frequencies of the FMU's shape sets (link.f_*[k], Hz):")
    for k in range(1, modes + 1):
        print(f"  k = {k}:  in-plane {values[f'link.f_in[{k}]']:9.2f}   "
              f"out-of-plane {values[f'link.f_out[{k}]']:9.2f}")
    print("\nwhole-machine natural frequencies (pkm machine-modes):")
    print(pkm("machine-modes"))

    start = time.perf_counter()
    r = fmpy.simulate_fmu(fmu, input=impulse_signal(), output_interval=1e-5,
                          output=TOOL_DR + TOOL_R + ["energy.total"])
    wall = time.perf_counter() - start
    csv = out / "fmu_impulse.csv"
    fmpy.write_csv(str(csv), r)
    png = out / "fmu_impulse.png"
    pkm("plot-tooltip", "--csv", str(csv), "--out", str(png),
        "--label", "PkmFlex.fmu through fmpy: impulse (1, 1, 10) N at 10 ms")
    after = r["time"] >= 0.01
    ptp = [np.ptp(r[n][after]) * 1e6 for n in TOOL_DR]
    print(f"impulse F_tool = (1, 1, 10) N at t = 10 ms for 0.1 ms, communication step 1e-5 s "
          f"to 0.05 s: {len(r)} points, {wall:.2f} s wall ({0.05 / wall:.3f}x real time)")
    print(f"peak-to-peak of tool.dr after the pulse: x {ptp[0]:.4f} um, y {ptp[1]:.4f} um, "
          f"z {ptp[2]:.4f} um")
    print(f"wrote {csv}\nwrote {png}")


if __name__ == "__main__":
    main()
