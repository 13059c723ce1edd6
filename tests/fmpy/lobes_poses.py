"""The stability lobes of the machine at q_a0 and at two other poses (issue 16 item 3):
runs `pkm lobes --machine --json` at each pose and overlays the discretisation's a_lim.

usage: python tests/fmpy/lobes_poses.py --out DIR [--rpm FROM:TO:COUNT]
writes DIR/machine_<name>.json (pkm's output) and DIR/poses.png, prints the lowest a_lim
per pose."""
import argparse
import json
import pathlib
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from pkmfmu import PKM  # noqa: E402

# Poses in deg and m (theta_1..3, d_1..3); q_a0 of MODEL.md first. (Raising all three
# sliders alike only translates the machine vertically, which leaves its dynamics as
# they are: the other poses move one slider or the carriages.)
POSES = {
    "q0": "30,140,280,0.164,0.163,0.163",
    "slider1": "30,140,280,0.174,0.163,0.163",
    "tilted": "40,150,290,0.154,0.163,0.173",
}
# The default cut of MILLING.md (helix 30 deg, slotting, Al7075) on the cell's machine
# (damping.zeta = 0.02).
CUT = ["--zeta", "0.02", "--helix", "30"]


def lobes(pose, rpm):
    out = subprocess.run([str(PKM), "lobes", "--machine", "--pose", pose, *CUT, "--rpm", rpm,
                          "--json"], check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--rpm", default="10000:40000:121")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(10, 5))
    for name, pose in POSES.items():
        d = lobes(pose, a.rpm)
        (out / f"machine_{name}.json").write_text(json.dumps(d, indent=1))
        curve = d["sd"]
        rpm = curve["rpm"]
        alim = [x * 1e3 if x is not None else float("nan") for x in curve["a_lim_m"]]
        k = min(range(len(alim)), key=lambda i: alim[i] if alim[i] == alim[i] else 1e9)
        print(f"{name:7s} pose {pose}: lowest a_lim {alim[k]:.4f} mm at {rpm[k]:.0f} rpm "
              f"(chatter {curve['chatter_hz'][k]:.1f} Hz)")
        ax.plot(rpm, alim, label=f"{name} ({pose})")
    ax.set_xlabel("spindle speed n [rpm]")
    ax.set_ylabel("a_lim [mm]")
    ax.set_title("stability lobes of the machine (semi-discretisation, m = 40): default cut, "
                 "damping.zeta = 0.02")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "poses.png", dpi=100)
    print(f"wrote {out / 'poses.png'}")


if __name__ == "__main__":
    main()
