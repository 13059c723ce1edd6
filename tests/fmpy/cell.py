"""The milling cell (MILLING.md Sec. 5) through our own fixed-step co-simulation master
on fmpy: PkmFlex.fmu (the machine) and MillingForce.fmu (the cutting force), both
instantiated with fmpy's low-level FMU2Slave.

Coupling: MillingForce.F_tool[i] -> PkmFlex.F_tool[i] (the force on the tool) and
PkmFlex.tool.deviation[i] -> MillingForce.dr[i] (the total tooltip deviation of the
regenerative chip thickness), i = 1..3; the master drives MillingForce.a_p (the depth
profile), n and f_z.

Time grid: t_k = k h exactly as libcosim computes it (integer nanoseconds: t_k =
(k * h_ns) / 1e9 and the step t_{k+1} - t_k in doubles), so the FMUs see the same
communication points in both masters.

Order of exchange at each communication point t_k (`order`):

- "machine-first" (default): read PkmFlex.tool.deviation (and tool.v) -> set
  MillingForce.dr (and, with derivatives="both", its input derivatives d(dr)/dt =
  tool.v, exact while no motion is commanded) -> read MillingForce.F_tool (now the force
  for the deviation at t_k) and, with derivatives "force" or "both", its first output
  derivatives -> set PkmFlex.F_tool (and fmi2SetRealInputDerivatives) -> doStep both.
  PkmFlex's deviation depends directly on no force input (ModelStructure: only on the
  motion commands, which the cell leaves at zero), so this
  order has no algebraic loop and the only lag is the hold over the step.
- "jacobi": read the outputs of both FMUs as they left the last step, then set all
  inputs, then doStep both: libcosim's fixed_step_algorithm (every simulator steps,
  then the outputs are transferred; an input set after a step reaches the FMU at the
  start of the next one). The force at t_k is then the one MillingForce computed for
  the deviation it was given at t_{k-1}.

Holds (`derivatives`): "none" = zero-order hold of every coupling variable (libcosim
has no input derivatives); "force" = first-order hold of F_tool through MillingForce's
output derivatives; "both" = also of dr through tool.v. (For the default cut the
first-order hold is not more accurate than the zero-order one at h >= 1.25 us: the edge
force enters and leaves a tooth within the helix lag, about 18 us at a_p = 0.1 mm, and
the linear extrapolation overshoots these near-jumps; see test_cell.py.)

Initialization mirrors libcosim's: parameters before fmi2SetupExperiment (no tolerance,
no stop time), fmi2EnterInitializationMode, two iterations of (set inputs, get outputs,
transfer), fmi2ExitInitializationMode, get outputs, transfer.

usage: python tests/fmpy/cell.py --depth MM --speed RPM --stop S --step H --out DIR
           [--ramp S] [--exit S] [--order machine-first|jacobi]
           [--derivatives none|force|both] [--modes-hz F1,F2,...] [--compare-libcosim]
writes DIR/cell.csv (time, tool.deviation[1..3], F_tool[1..3], a_p) and DIR/cell.png.
"""
import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Integer, fmi2Real, fmi2ValueReference

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from pkmfmu import PKM, ROOT, capturing_callbacks  # noqa: E402

FMU_DIR = pathlib.Path(os.environ.get("PKMFLEX_FMU_DIR", ROOT / "target" / "fmu"))
MACHINE_FMU = FMU_DIR / "PkmFlex.fmu"
PROCESS_FMU = FMU_DIR / "MillingForce.fmu"
SSP = FMU_DIR / "MillingCell.ssp"

# The cell's machine parameters (MILLING.md Sec. 5; the same values as MillingCell.ssp,
# which test_ssp.py checks): lightly damped links, the linearized method.
MACHINE_PARAMETERS = {"damping.zeta": 0.02, "solver.method": 2}

DEVIATION = [f"tool.deviation[{i}]" for i in (1, 2, 3)]
R_CMD = [f"tool.r_cmd[{i}]" for i in (1, 2, 3)]
VELOCITY = [f"tool.v[{i}]" for i in (1, 2, 3)]
FORCE = [f"F_tool[{i}]" for i in (1, 2, 3)]
DR = [f"dr[{i}]" for i in (1, 2, 3)]
ORDERS = ("machine-first", "jacobi")
DERIVATIVES = ("none", "force", "both")


def time_grid(stop, step):
    """Communication points as libcosim computes them: integer nanoseconds, converted to
    seconds by one division (std::chrono duration_cast to double seconds)."""
    h_ns = int(round(step * 1e9))
    if abs(h_ns - step * 1e9) > 1e-6 * step * 1e9:
        raise ValueError(f"step {step} s is not a whole number of nanoseconds")
    n = int(round(stop / step))
    return np.array([(k * h_ns) / 1e9 for k in range(n + 1)])


@dataclass
class DepthProfile:
    """Axial depth of cut a_p(t) (m): 0 before `start`, a linear ramp to `depth` over
    `ramp` seconds, held, and (with `exit`) a linear ramp back to 0 from `exit` over
    `ramp` seconds. ramp = 0 is a step."""
    depth: float
    ramp: float = 0.0
    start: float = 0.0
    exit: float | None = None

    def __call__(self, t):
        def rise(x):
            if self.ramp <= 0:
                return 1.0 if x >= 0 else 0.0
            return min(max(x / self.ramp, 0.0), 1.0)
        a = rise(t - self.start)
        if self.exit is not None:
            a = min(a, 1.0 - rise(t - self.exit))
        return self.depth * a

    def is_constant(self):
        return self.ramp <= 0 and self.start <= 0 and self.exit is None


@dataclass
class CellResult:
    """Time series of a cell run at the communication points."""
    t: np.ndarray
    deviation: np.ndarray          # (N, 3) m, PkmFlex.tool.deviation
    force: np.ndarray              # (N, 3) N, MillingForce.F_tool as passed to PkmFlex
    a_p: np.ndarray                # (N,) m, the depth set at t_k for the step from t_k
    wall: float = 0.0              # s of the stepping loop
    master: str = ""
    extra: dict = field(default_factory=dict)

    def write_csv(self, path):
        cols = np.column_stack([self.t, self.deviation, self.force, self.a_p])
        header = ",".join(["time"] + DEVIATION + FORCE + ["a_p"])
        np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt="%.17g")


class Slave:
    """One FMU through fmpy's FMU2Slave, log messages kept, Real access through
    preallocated ctypes arrays (one FMI call per group of variables)."""

    def __init__(self, fmu, name):
        self.path = str(fmu)
        if not pathlib.Path(self.path).exists():
            raise FileNotFoundError(f"{self.path} does not exist (build the FMUs first)")
        self.md = read_model_description(self.path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(self.path)
        self.name = name
        self.messages = []
        self._callbacks = cb = capturing_callbacks(self)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=False)

    def var(self, name):
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"{pathlib.Path(self.path).name} has no variable '{name}'") from None

    def set(self, values):
        """Sets variables by name, each with its own type."""
        for name, value in values.items():
            v = self.var(name)
            vr = [v.valueReference]
            if v.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def reals(self, names):
        """(getter, setter, set-derivatives, get-derivatives) for the Real variables
        `names`, each one FMI call on preallocated arrays."""
        n = len(names)
        vr = (fmi2ValueReference * n)(*[self.var(x).valueReference for x in names])
        buf = (fmi2Real * n)()
        order = (fmi2Integer * n)(*([1] * n))
        f, c = self.fmu, self.fmu.component

        def get():
            f.fmi2GetReal(c, vr, n, buf)
            return buf[:]

        def put(values):
            buf[:] = values
            f.fmi2SetReal(c, vr, n, buf)

        def put_der(values):
            buf[:] = values
            f.fmi2SetRealInputDerivatives(c, vr, n, order, buf)

        def get_der():
            f.fmi2GetRealOutputDerivatives(c, vr, n, order, buf)
            return buf[:]

        return get, put, put_der, get_der

    def errors(self, discard=False):
        """Messages logged with status fmi2Error or worse (or fmi2Discard with `discard`)."""
        return [m for s, _, m in self.messages if s >= (2 if discard else 3)]

    def free(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def run_cell(depth=1e-4, speed=None, stop=0.02, step=1e-5, order="machine-first",
             derivatives="none", machine_fmu=MACHINE_FMU, process_fmu=PROCESS_FMU,
             machine_parameters=None, process_parameters=None, feed=None, motion=None,
             replay_from=None, record=()):
    """Runs the cell with our master; returns a CellResult with the values at every
    communication point t_0 .. t_N (force = the F_tool given to PkmFlex for the step
    starting there; at t_N the last value read).

    depth: a_p in m (a number) or a DepthProfile / any function of t; speed: n in rpm
    (None: the FMU's start); feed: f_z in m (None: the FMU's start). machine_parameters
    default to MACHINE_PARAMETERS; process_parameters to none (the FMU's defaults).

    motion: a commanded motion (toolpath.py's Motion): at every t_k before the exchange,
    motion.at(t) gives (tool offset, its rate, f_z, feed direction), set as PkmFlex
    tool.r_cmd with its input derivatives (the velocity feed-forward) and MillingForce
    f_z and feed_direction (overriding `feed`).
    replay_from: a step index k; the FMU states of both slaves are taken at t_k, the run
    goes on to the end, the states are restored and t_k..t_N run again; the replayed
    deviation and force are in extra["replay"] (the FMU state round trip).
    record: names of further PkmFlex outputs, read at every t_k into extra["record"]."""
    if order not in ORDERS:
        raise ValueError(f"order '{order}' is not one of {ORDERS}")
    if derivatives not in DERIVATIVES:
        raise ValueError(f"derivatives '{derivatives}' is not one of {DERIVATIVES}")
    profile = depth if callable(depth) else DepthProfile(float(depth))
    ts = time_grid(stop, step)
    pkm = Slave(machine_fmu, "PkmFlex")
    mf = None
    try:
        mf = Slave(process_fmu, "MillingForce")
        # Parameters before fmi2SetupExperiment, as libcosim does.
        pkm.set(MACHINE_PARAMETERS if machine_parameters is None else machine_parameters)
        mf.set(process_parameters or {})
        for s in (pkm, mf):
            s.fmu.setupExperiment(tolerance=None, startTime=float(ts[0]))
            s.fmu.enterInitializationMode()
        get_dev, _, _, _ = pkm.reals(DEVIATION)
        get_v, _, _, _ = pkm.reals(VELOCITY)
        _, put_force, put_force_der, _ = pkm.reals(FORCE)
        _, put_dr, put_dr_der, _ = mf.reals(DR)
        get_force, _, _, get_force_der = mf.reals(FORCE)
        _, put_ap, _, _ = mf.reals(["a_p"])
        if motion is not None:
            _, put_cmd, put_cmd_der, _ = pkm.reals(R_CMD)
            _, put_cut, _, _ = mf.reals(["f_z", "feed_direction"])
        get_recorded = pkm.reals(list(record))[0] if record else None
        fixed = {}
        if speed is not None:
            fixed["n"] = float(speed)
        if feed is not None:
            fixed["f_z"] = float(feed)

        # Initialization: libcosim's two iterations, then exit and transfer.
        mf.set(fixed)
        put_ap([profile(ts[0])])
        dev, force = get_dev(), get_force()
        for _ in range(2):
            put_dr(dev)
            put_force(force)
            dev, force = get_dev(), get_force()
        for s in (pkm, mf):
            s.fmu.exitInitializationMode()

        n = len(ts)
        first = derivatives in ("force", "both")
        dr_rate = derivatives == "both"
        zero = [0.0, 0.0, 0.0]
        pkm_step, mf_step = pkm.fmu.fmi2DoStep, mf.fmu.fmi2DoStep
        cp, cm = pkm.fmu.component, mf.fmu.component

        def run(k0, states=None):
            """Steps from t_k0 to the end; the values at t_k0..t_N, and the FMU states
            at t_{replay_from} if asked for."""
            deviation = np.empty((n - k0, 3))
            forces = np.empty((n - k0, 3))
            a_p = np.empty(n - k0)
            recorded = np.empty((n - k0, len(record)))
            for k in range(k0, n):
                t = ts[k]
                if states is not None and k == replay_from:
                    states.extend([pkm.fmu.getFMUstate(), mf.fmu.getFMUstate()])
                a = profile(t)
                if motion is not None:
                    r, v, f_z, psi = motion.at(t)
                    put_cmd(r)
                    put_cmd_der(v)
                    put_cut([f_z, psi])
                if order == "jacobi":
                    # Every output as the last step left it, then every input.
                    dev, force = get_dev(), get_force()
                    dforce = get_force_der() if first else zero
                    v = get_v() if dr_rate else None
                    put_ap([a])
                    put_dr(dev)
                    if dr_rate:
                        put_dr_der(v)
                else:
                    put_ap([a])
                    dev = get_dev()
                    put_dr(dev)
                    if dr_rate:
                        put_dr_der(get_v())
                    force = get_force()
                    dforce = get_force_der() if first else zero
                put_force(force)
                if first:
                    put_force_der(dforce)
                deviation[k - k0] = dev
                forces[k - k0] = force
                a_p[k - k0] = a
                if get_recorded is not None:
                    recorded[k - k0] = get_recorded()
                if k == n - 1:
                    break
                h = ts[k + 1] - t
                pkm_step(cp, t, h, 1)
                mf_step(cm, t, h, 1)
            return deviation, forces, a_p, recorded

        states = []
        start = time.perf_counter()
        deviation, forces, a_p, recorded = run(0, states)
        wall = time.perf_counter() - start
        result = CellResult(ts, deviation, forces, a_p, wall,
                            master=f"fmpy ({order}, derivatives {derivatives})")
        if record:
            result.extra["record"] = recorded
        if replay_from is not None:
            pkm.fmu.setFMUstate(states[0])
            mf.fmu.setFMUstate(states[1])
            result.extra["replay"] = run(replay_from)[:2]
            pkm.fmu.freeFMUstate(states[0])
            mf.fmu.freeFMUstate(states[1])
        return result
    except Exception as e:
        # fmpy raises on a refused step; the reason is in the messages (a discarded step
        # logs with fmi2Discard, an error with fmi2Error).
        msgs = pkm.errors(discard=True) + (mf.errors(discard=True) if mf else [])
        if msgs:
            raise RuntimeError(f"{e}; FMU messages: {' | '.join(msgs[-5:])}") from e
        raise
    finally:
        pkm.free()
        if mf is not None:
            mf.free()


def require_fmus(fmu_dir=None):
    """Raises FileNotFoundError naming the missing FMUs of the cell."""
    d = pathlib.Path(fmu_dir or FMU_DIR)
    missing = [n for n in ("PkmFlex", "MillingForce") if not (d / f"{n}.fmu").exists()]
    if missing:
        raise FileNotFoundError(f"{', '.join(missing)}.fmu missing in {d}: build the FMUs "
                                f"first (`pkm package-fmu` writes both)")


def package_ssp(out_dir, fmu_dir=None, options=(), pkm=PKM):
    """Runs `pkm package-ssp [options]` on the FMUs of `fmu_dir` into
    out_dir/MillingCell.ssp; returns its path."""
    require_fmus(fmu_dir)
    out = pathlib.Path(out_dir) / "MillingCell.ssp"
    subprocess.run([str(pkm), "package-ssp", "--fmu-dir", str(fmu_dir or FMU_DIR), "--out",
                    str(out), *options], check=True, capture_output=True, text=True)
    return out


def fmu_start(fmu, name):
    """Start value of `name` in the FMU's model description (as a float)."""
    md = read_model_description(str(fmu))
    v = next((x for x in md.modelVariables if x.name == name), None)
    if v is None:
        raise KeyError(f"{fmu} has no variable '{name}'")
    return float(v.start)


def machine_modes(pkm=PKM, zeta=MACHINE_PARAMETERS["damping.zeta"], min_participation=0.05):
    """Natural frequencies (Hz) of the machine with its servo and the cell's damping
    (`pkm machine-modes --zeta Z --json`), those whose tooltip participation exceeds
    `min_participation`, as (frequency, kind)."""
    out = subprocess.run([str(pkm), "machine-modes", "--zeta", str(zeta), "--json"],
                         check=True, capture_output=True, text=True).stdout
    modes = json.loads(out)["servo"]["modes"]
    return [(m["frequency_hz"], m["kind"]) for m in modes
            if m["tool_participation"] > min_participation]


def spectrum(t, x):
    """One-sided amplitude spectrum of x(t) (uniform t) with a Hann window, amplitude
    corrected (a sine of amplitude A reads A at its bin)."""
    x = np.asarray(x) - np.mean(x)
    w = np.hanning(len(x))
    X = np.fft.rfft(x * w)
    f = np.fft.rfftfreq(len(x), t[1] - t[0])
    return f, 2.0 * np.abs(X) / np.sum(w)


def plot(result, path, teeth, speed, modes, settle, until=None):
    """DIR/cell.png: the tool vibration (x, y), the cutting forces, and the spectrum of
    the vibration after `settle` s with the tooth-passing harmonics and the machine's
    modes marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    r = result
    ms = r.t * 1e3
    fig, ax = plt.subplots(3, 1, figsize=(11, 11), constrained_layout=True)
    for i, lab in enumerate("xy"):
        ax[0].plot(ms, r.deviation[:, i] * 1e6, lw=0.8, label=f"tool.deviation {lab}")
    ax[0].set(xlabel="time [ms]", ylabel="tool vibration [µm]",
              title=f"milling cell, {r.master}: a_p up to {np.max(r.a_p) * 1e3:.3g} mm, "
                    f"n = {speed:.0f} rpm, h = {(r.t[1] - r.t[0]) * 1e6:.3g} µs")
    ax[0].legend(loc="upper right")
    ax[0].grid(alpha=0.3)
    for i, lab in enumerate("xyz"):
        ax[1].plot(ms, r.force[:, i], lw=0.8, label=f"F_tool {lab}")
    ax[1].set(xlabel="time [ms]", ylabel="cutting force on the tool [N]")
    ax[1].legend(loc="upper right")
    ax[1].grid(alpha=0.3)
    sel = (r.t >= settle) & (r.t < (until if until is not None else np.inf))
    if np.count_nonzero(sel) < 16:
        sel = r.t >= r.t[len(r.t) // 2]
    f_tp = teeth * speed / 60.0
    fmax = max(6 * f_tp, max([m[0] for m in modes], default=0) * 1.15)
    fmin = 10.0
    for i, lab in enumerate("xy"):
        f, a = spectrum(r.t[sel], r.deviation[sel, i])
        keep = (f >= fmin) & (f <= fmax)
        ax[2].loglog(f[keep], a[keep] * 1e6, lw=0.8, label=f"{lab}")
    for k in range(1, int(fmax / f_tp) + 1):
        ax[2].axvline(k * f_tp, color="0.5", ls="--", lw=0.7)
        if k <= 3:
            ax[2].text(k * f_tp, 1.0, f" {k}·f_tp", transform=ax[2].get_xaxis_transform(),
                       va="top", fontsize=7, color="0.4")
    labelled = 0.0
    for fm, kind in sorted(modes):
        if fmin <= fm <= fmax:
            ax[2].axvline(fm, color="tab:red", ls=":", lw=0.9)
            if fm > 1.08 * labelled:      # one label per cluster of close modes
                ax[2].text(fm, 0.02, f" {fm:.0f} Hz", transform=ax[2].get_xaxis_transform(),
                           rotation=90, fontsize=7, color="tab:red", va="bottom")
                labelled = fm
    ax[2].set(xlabel="frequency [Hz]", ylabel="amplitude [µm]", xlim=(fmin, fmax),
              title=f"spectrum of the vibration after {r.t[sel][0] * 1e3:.1f} ms "
                    f"(grey: tooth passing f_tp = {f_tp:.0f} Hz and harmonics; red: machine "
                    f"modes with the servo)")
    ax[2].legend(loc="upper right")
    ax[2].grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def difference(a, b):
    """Largest differences between two runs on the same grid, absolute and relative to
    the largest magnitude of each signal in `a`."""
    out = {}
    for key in ("deviation", "force"):
        x, y = getattr(a, key), getattr(b, key)
        d = float(np.max(np.abs(x - y)))
        scale = float(np.max(np.abs(x)))
        out[key] = (d, d / scale if scale > 0 else float("nan"))
    return out


def deviation_at(fine, coarse, fine_step):
    """The deviation of run `fine` (communication step `fine_step`) at the communication
    points of run `coarse` (a multiple of it), for comparing a cell with itself at a
    smaller step."""
    at = np.searchsorted(np.round(fine.t / fine_step), np.round(coarse.t / fine_step))
    return fine.deviation[at]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--depth", type=float, default=0.1, help="axial depth of cut a_p (mm)")
    ap.add_argument("--speed", type=float, default=None, help="spindle speed n (rpm; "
                    "default: MillingForce's start value)")
    ap.add_argument("--stop", type=float, default=0.05, help="stop time (s)")
    ap.add_argument("--step", type=float, default=1e-5, help="communication step h (s)")
    ap.add_argument("--ramp", type=float, default=0.005, help="ramp-in (and out) time of "
                    "the depth (s)")
    ap.add_argument("--exit", type=float, default=None, help="time the ramp out starts (s)")
    ap.add_argument("--order", choices=ORDERS, default="machine-first")
    ap.add_argument("--derivatives", choices=DERIVATIVES, default="none")
    ap.add_argument("--modes-hz", default=None, help="machine modes to mark (Hz, comma "
                    "separated; default: pkm machine-modes)")
    ap.add_argument("--fmu-dir", default=str(FMU_DIR))
    ap.add_argument("--compare-libcosim", action="store_true", help="also run the cell in "
                    "libcosim (from MillingCell.ssp) and report the difference")
    ap.add_argument("--out", default=str(ROOT / "out" / "cell"))
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = pathlib.Path(args.fmu_dir)
    machine, process = fmu_dir / "PkmFlex.fmu", fmu_dir / "MillingForce.fmu"
    speed = args.speed if args.speed is not None else fmu_start(process, "n")
    teeth = int(fmu_start(process, "teeth"))
    profile = DepthProfile(args.depth * 1e-3, ramp=args.ramp, exit=args.exit)
    res = run_cell(profile, speed=speed, stop=args.stop, step=args.step, order=args.order,
                   derivatives=args.derivatives, machine_fmu=machine, process_fmu=process)
    print(f"{res.master}: {len(res.t) - 1} steps of {args.step:g} s to {args.stop:g} s in "
          f"{res.wall:.2f} s wall: {args.stop / res.wall:.4f} simulated s per wall s")
    res.write_csv(out / "cell.csv")
    if args.modes_hz:
        modes = [(float(x), "") for x in args.modes_hz.split(",") if x.strip()]
    else:
        modes = machine_modes()
    # The steady cut: the second half of the time at full depth (before the ramp out).
    until = args.exit if args.exit is not None else args.stop
    settle = args.ramp + 0.5 * (until - args.ramp)
    plot(res, out / "cell.png", teeth, speed, modes, settle, until)
    tail = (res.t >= settle) & (res.t < until)
    print(f"from {settle * 1e3:.1f} to {until * 1e3:.1f} ms: vibration peak-to-peak x {np.ptp(res.deviation[tail, 0]) * 1e6:.3f} µm, "
          f"y {np.ptp(res.deviation[tail, 1]) * 1e6:.3f} µm; mean force "
          f"({', '.join(f'{x:.3f}' for x in res.force[tail].mean(axis=0))}) N")
    print(f"wrote {out / 'cell.csv'}\nwrote {out / 'cell.png'}")
    if args.compare_libcosim:
        import cell_libcosim
        ssp = fmu_dir / "MillingCell.ssp"
        lc = cell_libcosim.run_ssp(ssp, profile, speed=speed, stop=args.stop, step=args.step)
        print(f"libcosim {cell_libcosim.version()} ({ssp}): {args.stop / lc.wall:.4f} "
              f"simulated s per wall s")
        ours = res
        if (args.order, args.derivatives) != ("jacobi", "none"):
            ours = run_cell(profile, speed=speed, stop=args.stop, step=args.step,
                            order="jacobi", derivatives="none", machine_fmu=machine,
                            process_fmu=process)
        for label, r in [("fmpy (jacobi, no derivatives), libcosim's order", ours)] + (
                [(res.master, res)] if ours is not res else []):
            d = difference(lc, cell_libcosim.align(r, lc))
            print(f"libcosim vs {label}: max |Δ deviation| = {d['deviation'][0]:.3e} m "
                  f"({d['deviation'][1]:.2e} of its peak), max |Δ F_tool| = "
                  f"{d['force'][0]:.3e} N ({d['force'][1]:.2e} of its peak)")


if __name__ == "__main__":
    main()
