"""The solver methods of PkmFlex on a chattering cut (the cell of cell.py, 0.6 mm deep):
the error of radau at its default tolerance, of linearized at several refresh distances
and of auto against radau at rtol 1e-10, as a fraction of the peak deviation, by tenth
of the run; the error of the cell itself at its communication step (radau at rtol 1e-10
at h against h/8: the cutting force is held over a step); and the communication points
where the cutting force of linearized differs most from the reference's (a tooth
leaving the cut in one run and not in the other).
Writes DIR/chatter_methods.csv (one row per run) when --out is given.

usage: python tests/fmpy/chatter_methods.py [--stop S] [--refresh D,D,...] [--out DIR]
"""
import argparse
import csv
import pathlib
import time

import numpy as np

import cell

TIGHT = {"solver.method": 1, "solver.rtol": 1e-10, "solver.atol": 1e-14}


STEP = 1e-5


def run(params, stop, depth, step=STEP):
    p = dict(cell.MACHINE_PARAMETERS)
    p.update(params)
    start = time.perf_counter()
    r = cell.run_cell(depth=depth, stop=stop, step=step, machine_parameters=p)
    return r, time.perf_counter() - start


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=0.02)
    ap.add_argument("--depth", type=float, default=0.6e-3)
    ap.add_argument("--refresh", default="3e-6,5e-6,1e-5,2e-5")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    ref, ref_wall = run(TIGHT, args.stop, args.depth)
    peak = np.abs(ref.deviation - ref.deviation[0]).max()
    print(f"chattering cut: a_p = {args.depth * 1e3:g} mm, {args.stop} s, h = 1e-5 s; "
          f"peak |deviation - deviation(0)| = {peak * 1e6:.2f} um (radau rtol 1e-10, "
          f"{ref_wall:.2f} s wall)")
    fine, _ = run(TIGHT, args.stop, args.depth, STEP / 8)
    own = np.abs(cell.deviation_at(fine, ref, STEP / 8) - ref.deviation).max(axis=1) / peak
    print(f"the cell itself at h = {STEP:g} against h/8 (radau rtol 1e-10 both): "
          f"{own.max():.2e} of the peak; by tenth "
          + " ".join(f"{x.max():.1e}" for x in np.array_split(own, 10)))
    runs = [("radau (rtol 1e-6)", {"solver.method": 1})]
    runs += [(f"linearized, refresh {d} m", {"solver.method": 2,
                                             "solver.refresh_distance": float(d)})
             for d in args.refresh.split(",")]
    runs += [("auto (default)", {"solver.method": 3})]
    rows = []
    print(f"{'run':<32} {'wall [s]':>8} {'error/peak':>11}   by tenth of the run")
    for name, params in runs:
        r, wall = run(params, args.stop, args.depth)
        e = np.abs(r.deviation - ref.deviation).max(axis=1) / peak
        tenths = [x.max() for x in np.array_split(e, 10)]
        print(f"{name:<32} {wall:>8.2f} {e.max():>11.2e}   "
              + " ".join(f"{x:.1e}" for x in tenths))
        rows.append([name, wall, e.max()] + tenths)
        if name.startswith("linearized, refresh 1e-5"):
            df = np.abs(r.force - ref.force).max(axis=1)
            worst = np.argsort(df)[::-1][:3]
            for k in sorted(worst):
                print(f"    t = {ref.t[k] * 1e3:.2f} ms: |F_tool| {np.abs(ref.force[k]).max():.2f} N "
                      f"(reference) against {np.abs(r.force[k]).max():.2f} N, deviation "
                      f"error {e[k]:.1e} of the peak")
    if args.out:
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "chatter_methods.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["run", "wall_s", "error_over_peak"] + [f"tenth_{k}" for k in range(1, 11)])
            w.writerows(rows)
        print(f"wrote {out / 'chatter_methods.csv'}")


if __name__ == "__main__":
    main()
