"""The lobes of the machine from its tool-point modal table against those of its full
state-space model: `pkm frf --json` gives f_n, zeta and the modal stiffness per
direction of every mode (the table a user types into a lobe program); `pkm lobes
--modes-x/-y/-z` of that table is compared with `pkm lobes --machine` (the complete
model, cross receptances included), default cut with a 30 deg helix, damping.zeta = 0.02.

usage: python tests/fmpy/lobes_modal_table.py [--rpm FROM:TO:COUNT]"""
import argparse
import json
import pathlib
import subprocess
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from pkmfmu import PKM  # noqa: E402


def run(*args):
    return json.loads(subprocess.run([str(PKM), *args], capture_output=True, text=True,
                                     check=True).stdout)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpm", default="10000:40000:31")
    a = ap.parse_args(argv)
    frf = run("frf", "--zeta", "0.02", "--json", "--points", "10")
    dirs = [[], [], []]
    for m in frf["modes"]:
        if not m["oscillatory"] or m["frequency_hz"] > 5000:
            continue
        for j, k in enumerate(m["modal_stiffness"]):
            if k is not None and k > 0:
                dirs[j].append(f"{m['frequency_hz']}:{m['damping_ratio']}:{k}")
    modes = []
    for j, option in enumerate(["--modes-x", "--modes-y", "--modes-z"]):
        if dirs[j]:
            modes += [option, ",".join(dirs[j])]
    table = run("lobes", *modes, "--helix", "30", "--rpm", a.rpm, "--json")
    full = run("lobes", "--machine", "--zeta", "0.02", "--helix", "30", "--rpm", a.rpm, "--json")
    for method in ("zoa", "sd"):
        pairs = [(x, y) for x, y in zip(table[method]["a_lim_m"], full[method]["a_lim_m"])
                 if x and y]
        rel = [x / y - 1 for x, y in pairs]
        print(f"{method}: modal table against the state-space model: mean |rel. diff| "
              f"{sum(abs(r) for r in rel) / len(rel):.3f}, max {max(abs(r) for r in rel):.3f}; "
              f"lowest a_lim {min(x for x, _ in pairs) * 1e3:.4f} mm (table) and "
              f"{min(y for _, y in pairs) * 1e3:.4f} mm (state space)")


if __name__ == "__main__":
    main()
