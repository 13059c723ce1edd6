"""Chatter in the time domain: the milling cell (cell.py: PkmFlex.fmu + MillingForce.fmu
through our fmpy master) against the stability lobes of `pkm lobes --machine` for the
same machine, pose and cut.

The cut is the default of MillingForce.fmu (MILLING.md Sec. 3: 2 teeth, D = 2 mm, helix
30°, slotting, down-milling, feed along x, Al7075 K_tc, K_rc, K_ac); the lobes are asked
for the same (`--helix 30`; teeth, diameter, immersion, mode, feed angle and the cutting
coefficients are `pkm lobes`'s defaults, which are the same), the machine with the cell's
`damping.zeta` (`--zeta`) at the same pose (`--pose`, FMU `q0.theta[i]`, `q0.d[i]`).
The edge coefficients K_te, K_re, K_ae: see EDGES below.

Classification (`classify`): a cut is a delay equation with tooth-period coefficients;
after the depth has ramped in, the tool vibration is the forced tooth-periodic motion
plus a deviation that the period map multiplies by its Floquet multipliers. The tooth
period τ is a whole number m of communication steps (the speed is snapped to it,
`snap_speed`), so the vibration sampled once per tooth period at each of the m phases is
m Poincaré sequences (x, y, z each). Their difference from one period to the next,
Δ_k = X_{k+1} − X_k, no longer holds the forced motion and changes by the same
multipliers; the dynamic mode decomposition of the snapshots Δ_k (3m channels, rank ≤ 6)
gives the multipliers, and the one whose mode holds most of the last snapshot is the
dominant multiplier μ of the cell. |μ| > 1: chatter. The chatter frequency is
f = |arg μ / 2π + q| / τ with the integer q that puts it on the largest peak of the
spectrum of Δ(t) = x(t) − x(t − τ) (the difference multiplies every harmonic of a
Floquet solution by the same 1 − 1/μ, so it keeps their proportions and removes the
tooth-passing harmonics), the rule of `milling::stability` for the lobes' frequency.
Fit window: from `settle` after the depth is reached, to the end or to where the
deviation reaches `linear_limit` (the teeth begin to leave the cut: the linear range
ends); a deviation beyond it within the first 12 periods of the window is chatter that
grew during the ramp.

usage:
  python tests/fmpy/chatter.py agreement [--speeds N1,N2,...] [--factors 0.9,1.1] ...
  python tests/fmpy/chatter.py sweep --rpm FROM:TO:COUNT --depths A1,A2,... (mm) ...
  python tests/fmpy/chatter.py steps [--speed N] [--m 40,80,160,320] ...
  python tests/fmpy/chatter.py forced [--speed N] [--depth MM] ...
  python tests/fmpy/chatter.py pose ...
(see --help of each). FMUs: --fmu-dir (default $PKMFLEX_FMU_DIR or target/fmu), pkm:
--pkm (default $PKMFLEX_PKM or target/release/pkm).
"""
import argparse
import concurrent.futures as cf
import csv
import json
import math
import os
import pathlib
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from cell import FMU_DIR, MACHINE_PARAMETERS, DepthProfile, run_cell  # noqa: E402
from pkmfmu import PKM, ROOT  # noqa: E402

# MillingForce.fmu's defaults (MILLING.md Sec. 3) that the lobes need to be told.
TEETH = 2
HELIX_DEG = 30.0
F_Z = 5e-6
# The edge coefficients of MillingForce's default Al7075 (N/m). `edges=False` sets them
# to 0 in the cell. They do not enter the lobes: with a geometric entry and exit they
# are a constant force per tooth in the cut and do not regenerate; but MillingForce
# switches a tooth off where its chip h <= 0, and in slotting the chip is 0 at entry and
# exit (h = f_z sin φ), so the vibration moves the switching instant: a tooth enters
# late by −Δy/(f_z Ω) when Δy = y(t) − y(t − τ) < 0, the other leaves early when
# Δy > 0, which together is a linear regenerative force −(K_te, K_re) a_p N Δy /
# (2π f_z) on average (4.6 times the cutting term K_tc N / 4 of F_x for the default cut).
EDGE_COEFFICIENTS = ("K_te", "K_re", "K_ae")


@dataclass
class Setup:
    """Machine and cut shared by the cell and the lobes."""
    zeta: float = MACHINE_PARAMETERS["damping.zeta"]
    pose: tuple | None = None      # θ1,θ2,θ3 (deg), d1,d2,d3 (m); None: q_a0
    edges: bool = True             # MillingForce's edge coefficients (else 0)
    helix: float = HELIX_DEG
    method: str = "linearized"     # PkmFlex solver.method
    extra_process: dict = field(default_factory=dict)

    def machine_parameters(self):
        p = dict(MACHINE_PARAMETERS)
        p["damping.zeta"] = self.zeta
        p["solver.method"] = {"radau": 1, "linearized": 2}[self.method]
        if self.pose is not None:
            for i in range(3):
                p[f"q0.theta[{i + 1}]"] = math.radians(self.pose[i])
                p[f"q0.d[{i + 1}]"] = self.pose[3 + i]
        return p

    def process_parameters(self):
        p = {"helix": math.radians(self.helix)}
        if not self.edges:
            p.update({k: 0.0 for k in EDGE_COEFFICIENTS})
        p.update(self.extra_process)
        return p

    def lobes_args(self):
        a = ["--machine", "--zeta", repr(self.zeta), "--helix", repr(self.helix)]
        if self.pose is not None:
            a += ["--pose", ",".join(repr(float(x)) for x in self.pose)]
        return a


def tooth_period(speed):
    return 60.0 / (TEETH * speed)


def snap_speed(speed, h_max=1e-5, m_min=100, m=None):
    """(speed, m, h): the speed nearest `speed` whose tooth period is m whole steps of a
    whole number of nanoseconds, with m = max(m_min, ceil(τ / h_max)) unless given."""
    tau = tooth_period(speed)
    if m is None:
        m = max(m_min, math.ceil(tau / h_max - 1e-9))
    h_ns = round(tau / m * 1e9)
    h = h_ns * 1e-9
    return 60.0 / (TEETH * m * h), m, h


def lobes(rpm, setup=Setup(), steps=160, multiplier_at=None, pkm=PKM, method="sd"):
    """`pkm lobes --json` at the speeds `rpm` (a list; one call per speed when they are
    not an even grid): {rpm, a_lim, chatter_hz, kind, zoa_a_lim, zoa_hz, [mu]}."""
    rpm = [float(x) for x in rpm]
    grids = []
    if len(rpm) > 2 and np.allclose(np.diff(rpm), rpm[1] - rpm[0], rtol=1e-9, atol=0):
        grids.append(f"{rpm[0]!r}:{rpm[-1]!r}:{len(rpm)}")
    else:
        grids += [f"{n!r}:{n!r}:1" for n in rpm]
    out = {k: [] for k in ("rpm", "a_lim", "chatter_hz", "kind", "zoa_a_lim", "zoa_hz", "mu",
                           "mu_hz")}
    for g in grids:
        cmd = [str(pkm), "lobes", *setup.lobes_args(), "--rpm", g, "--steps", str(steps),
               "--method", method, "--json"]
        if multiplier_at is not None:
            cmd += ["--multiplier-at", repr(float(multiplier_at))]
        j = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        d = j[method]
        out["rpm"] += d["rpm"]
        out["a_lim"] += d["a_lim_m"]
        out["chatter_hz"] += d["chatter_hz"]
        out["kind"] += d["kind"]
        out["zoa_a_lim"] += j["zoa"]["a_lim_m"]
        out["zoa_hz"] += j["zoa"]["chatter_hz"]
        if multiplier_at is not None:
            m = j["multiplier"]
            out["mu"] += [complex(r, i) for r, i in zip(m["re"], m["im"])]
            out["mu_hz"] += m["chatter_hz"]
    return out


@dataclass
class Classification:
    """The cell's dominant Floquet multiplier from its Poincaré samples."""
    chatter: bool
    mu: complex                    # dominant multiplier per tooth period
    growth_per_s: float            # ln|μ| / τ
    chatter_hz: float              # frequency of the growing (or slowest) deviation
    window: tuple                  # (t0, t1) of the fit
    deviation_start: float         # max |Δ| at t0 (m)
    deviation_end: float           # max |Δ| at t1 (m)
    envelope_growth_per_s: float   # slope of ln max|Δ_k| over the window (cross-check)
    saturated: bool                # the deviation reached linear_limit

    @property
    def abs_mu(self):
        return abs(self.mu)


def poincare_differences(dev, m, k0, k1):
    """Δ_k = X_{k+1} − X_k for the tooth periods k0 .. k1 (sample indices k m .. k m +
    m − 1), each flattened over the m phases and 3 directions: array (K, 3 m)."""
    X = np.stack([dev[k * m:(k + 1) * m].ravel() for k in range(k0, k1 + 1)])
    return np.diff(X, axis=0)


def dominant_multiplier(D, rank_max=6, rel_sv=1e-4):
    """Dominant Floquet multiplier of the difference sequences D (K, channels): the
    exact dynamic mode decomposition of the snapshots Δ_0 .. Δ_{K-1} (Schmid 2010, Tu et
    al. 2014), rank r ≤ rank_max singular values above rel_sv of the largest; the
    multiplier is the eigenvalue whose mode carries the largest part of the last
    snapshot (the deviation that is left). Returns (μ, all eigenvalues)."""
    X, Y = D[:-1].T, D[1:].T
    U, S, Vh = np.linalg.svd(X, full_matrices=False)
    r = int(max(2, min(rank_max, np.sum(S > rel_sv * S[0]))))
    U, S, V = U[:, :r], S[:r], Vh[:r].conj().T
    At = U.conj().T @ Y @ V / S
    lam, w = np.linalg.eig(At)
    Phi = Y @ V / S @ w
    b, *_ = np.linalg.lstsq(Phi, D[-1].astype(complex), rcond=None)
    weight = np.abs(b) * np.linalg.norm(Phi, axis=0)
    return complex(lam[np.argmax(weight)]), lam


def classify(res, m, speed, t_start, linear_limit=1.0e-6, min_periods=12):
    """Classifies a cell run (CellResult) whose depth is constant from `t_start` (s):
    m steps per tooth period, `speed` the snapped speed (rpm)."""
    tau = tooth_period(speed)
    h = res.t[1] - res.t[0]
    dev = res.deviation
    k0 = int(math.ceil(t_start / tau - 1e-9))
    kmax = (len(res.t) - 1) // m - 1
    D = poincare_differences(dev, m, k0, kmax)
    amp = np.max(np.abs(D), axis=1)
    over = np.nonzero(amp > linear_limit)[0]
    saturated = len(over) > 0
    k_end = int(over[0]) if saturated else len(amp)
    # Out of the linear range within the first periods of the window: the cut chattered
    # during the ramp (a deep cut), and what is left is bounded chatter whose fitted
    # multiplier is about 1; that is chatter.
    early = saturated and k_end < min_periods
    if k_end < min_periods:
        k_end = min(len(amp), min_periods)
    W = D[:k_end]
    mu, _ = dominant_multiplier(W)
    kk = np.arange(len(W))
    la = np.log(np.maximum(np.max(np.abs(W), axis=1), 1e-300))
    env = float(np.polyfit(kk, la, 1)[0]) / tau
    # Frequency: the spectrum of Δ(t) = x(t) − x(t − τ) over the window picks q.
    i0, i1 = (k0 + 1) * m, (k0 + k_end + 1) * m
    delta = dev[i0:i1, :] - dev[i0 - m:i1 - m, :]
    w = np.hanning(len(delta))
    nfft = 4 * len(delta)
    F = np.fft.rfft((delta - delta.mean(axis=0)) * w[:, None], axis=0, n=nfft)
    f = np.fft.rfftfreq(nfft, h)
    power = np.sum(np.abs(F) ** 2, axis=1)
    power[f < 5.0] = 0
    f_peak = f[np.argmax(power)]
    frac = math.atan2(mu.imag, mu.real) / (2 * math.pi)
    cands = [abs(frac + q) / tau for q in range(-int(f_peak * tau) - 2, int(f_peak * tau) + 3)]
    f_c = min(cands, key=lambda x: abs(x - f_peak))
    return Classification(
        chatter=bool(abs(mu) > 1.0 or early), mu=mu, growth_per_s=math.log(abs(mu)) / tau,
        chatter_hz=f_c, window=(float((k0 + 1) * tau), float((k0 + k_end + 1) * tau)),
        deviation_start=float(amp[0]), deviation_end=float(amp[k_end - 1]),
        envelope_growth_per_s=env, saturated=saturated)


@dataclass
class Run:
    """One cell run: speed (rpm, snapped), depth (m), its classification and cost."""
    speed: float
    depth: float
    m: int
    h: float
    stop: float
    result: Classification
    wall: float
    fmu_dir: str = ""


def run_point(speed, depth, setup=Setup(), m=None, h_max=1e-5, ramp=None, settle=None,
              duration=None, derivatives="none", fmu_dir=None, linear_limit=1e-6,
              keep=False):
    """Runs the cell at `speed` (snapped, see snap_speed) and constant depth `depth` (m)
    after a linear ramp-in over `ramp` s (default 40 ms), fits from `settle` s after the
    ramp (default 60 ms) to `duration` s after the ramp (default 0.36 s); returns a Run
    (and the CellResult with keep=True)."""
    speed, m, h = snap_speed(speed, h_max=h_max, m=m)
    tau = tooth_period(speed)
    ramp = 0.04 if ramp is None else ramp
    settle = 0.06 if settle is None else settle
    duration = 0.36 if duration is None else duration
    stop = round((ramp + duration) / tau) * tau
    n_steps = round(stop / h)
    stop = n_steps * h
    d = pathlib.Path(fmu_dir or FMU_DIR)
    t0 = time.perf_counter()
    res = run_cell(DepthProfile(depth, ramp=ramp), speed=speed, stop=stop, step=h,
                   derivatives=derivatives, machine_fmu=d / "PkmFlex.fmu",
                   process_fmu=d / "MillingForce.fmu",
                   machine_parameters=setup.machine_parameters(),
                   process_parameters=setup.process_parameters())
    wall = time.perf_counter() - t0
    c = classify(res, m, speed, ramp + settle, linear_limit=linear_limit)
    run = Run(speed, depth, m, h, stop, c, wall, str(d))
    return (run, res) if keep else run


def _run_kw(kw):
    return run_point(**kw)


def run_many(points, workers=None, progress=True):
    """run_point for each dict of keyword arguments in `points`, one process per cell
    (concurrent.futures), results in order; a progress line on a terminal."""
    workers = workers or os.cpu_count() or 1
    out = [None] * len(points)
    t0 = time.perf_counter()
    tty = progress and sys.stderr.isatty()
    with cf.ProcessPoolExecutor(max_workers=workers) as ex:
        futs = {ex.submit(_run_kw, p): i for i, p in enumerate(points)}
        for done, fut in enumerate(cf.as_completed(futs), 1):
            out[futs[fut]] = fut.result()
            if tty:
                el = time.perf_counter() - t0
                sys.stderr.write(f"\r{done}/{len(points)} runs, {el:.0f} s, "
                                 f"{done / el * 60:.1f} runs/min   ")
                sys.stderr.flush()
    if tty:
        sys.stderr.write("\n")
    return out


def predicted_multiplier(speed, depth, setup=Setup(), steps=160, pkm=PKM):
    """The lobes' critical multiplier at `speed`, `depth` (pkm lobes --multiplier-at) and
    its chatter frequency (Hz)."""
    lob = lobes([speed], setup, steps=steps, multiplier_at=depth, pkm=pkm)
    return lob["mu"][0], lob["mu_hz"][0]


AGREEMENT_SPEEDS = (2600.0, 4400.0, 5400.0, 6000.0, 7200.0, 9400.0, 15000.0)


def agreement(speeds=AGREEMENT_SPEEDS, factors=(0.9, 1.1), setup=Setup(edges=False),
              steps=160, workers=None, fmu_dir=None, pkm=PKM, **run_kw):
    """Item 2: at each speed (snapped) the lobes' a_lim, then the cell at factor × a_lim
    for each factor; rows of the table (dicts), one per run."""
    snapped = [snap_speed(n)[0] for n in speeds]
    lob = lobes(snapped, setup, steps=steps, pkm=pkm)
    points = []
    for n, a in zip(snapped, lob["a_lim"]):
        for f in factors:
            points.append(dict(speed=n, depth=f * a, setup=setup, fmu_dir=fmu_dir, **run_kw))
    runs = run_many(points, workers=workers)
    rows = []
    for p, r in zip(points, runs):
        i = snapped.index(p["speed"])
        a_lim, f_lobe = lob["a_lim"][i], lob["chatter_hz"][i]
        mu_pred, f_depth = predicted_multiplier(r.speed, r.depth, setup, steps=steps, pkm=pkm)
        c = r.result
        factor = r.depth / a_lim
        expect_chatter = factor > 1.0
        rows.append(dict(
            rpm=r.speed, a_lim_mm=a_lim * 1e3, kind=lob["kind"][i], factor=factor,
            depth_mm=r.depth * 1e3, lobes_abs_mu=abs(mu_pred), cell_abs_mu=c.abs_mu,
            lobes_arg_deg=math.degrees(math.atan2(mu_pred.imag, mu_pred.real)),
            cell_arg_deg=math.degrees(math.atan2(c.mu.imag, c.mu.real)),
            lobes_growth_per_s=math.log(abs(mu_pred)) / tooth_period(r.speed),
            cell_growth_per_s=c.growth_per_s,
            cell=("chatter" if c.chatter else "stable"),
            agrees=(c.chatter == expect_chatter),
            lobes_chatter_hz=f_lobe, cell_chatter_hz=c.chatter_hz,
            chatter_hz_error=(c.chatter_hz - f_lobe) / f_lobe,
            lobes_hz_at_depth=f_depth,
            window_s=f"{c.window[0]:.3f}-{c.window[1]:.3f}", saturated=c.saturated,
            m=r.m, h_us=r.h * 1e6, wall_s=r.wall))
    return rows


def write_rows(rows, path):
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def print_agreement(rows, out=sys.stdout):
    out.write(f"{'rpm':>8} {'kind':>5} {'a_lim mm':>9} {'factor':>6} {'|mu| lobes':>10} "
              f"{'|mu| cell':>10} {'cell':>8} {'agree':>5} {'f lobes':>8} {'f cell':>8} "
              f"{'f err':>7}\n")
    for r in rows:
        out.write(f"{r['rpm']:8.1f} {r['kind']:>5} {r['a_lim_mm']:9.5f} {r['factor']:6.3f} "
                  f"{r['lobes_abs_mu']:10.6f} {r['cell_abs_mu']:10.6f} {r['cell']:>8} "
                  f"{'yes' if r['agrees'] else 'NO':>5} {r['lobes_chatter_hz']:8.2f} "
                  f"{r['cell_chatter_hz']:8.2f} {r['chatter_hz_error'] * 100:6.2f}%\n")


def receptance(freqs_hz, setup=Setup(), pkm=PKM):
    """G(f) (K, 3, 3) complex of `pkm frf` at the frequencies `freqs_hz` (an even grid
    from f_1, K points) and G(0) (3, 3)."""
    f = np.asarray(freqs_hz, float)
    cmd = [str(pkm), "frf", "--zeta", repr(setup.zeta), "--from", repr(float(f[0])), "--to",
           repr(float(f[-1])), "--points", str(len(f)), "--spacing", "linear", "--json"]
    if setup.pose is not None:
        cmd += ["--pose", ",".join(repr(float(x)) for x in setup.pose)]
    j = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    assert np.allclose(j["frequency_hz"], f, rtol=1e-9), "pkm frf grid"
    G = np.array(j["receptance"]["re"]) + 1j * np.array(j["receptance"]["im"])
    return G, np.array(j["static_compliance"])


def forced_response(speed=30000.0, depth=1e-4, setup=Setup(), m=None, periods=None,
                    ramp=0.02, fmu_dir=None, pkm=PKM, harmonics_hz=20000.0):
    """Item 4: a stable cut run until the transient has died (`periods` tooth periods,
    default 1 s); its last tooth period against the forced response from the FRF:
    x(t) = G(0) F_0 + Σ_k 2 Re[G(k ω) F_k e^{i k ω t}], ω = 2π/τ, with F_k the Fourier
    coefficients of the force on the rigid tool (MillingForce with dr = 0: the nominal
    chip, which a tooth-periodic vibration leaves unchanged) held over each step (the
    zero-order hold of the master: F_k = DFT_k · (1 − e^{−ikωh}) / (ikωh)), k f_tp up
    to `harmonics_hz`. Also the same from the continuous force (no hold factor) and the
    surface location error: the y deviation when the tool tip (z = 0) passes φ = 0
    and φ = π, the two walls of the slot."""
    speed, m, h = snap_speed(speed, m=m)
    tau = tooth_period(speed)
    periods = periods or int(round(1.0 / tau))
    d = pathlib.Path(fmu_dir or FMU_DIR)
    stop = periods * m * h
    res = run_cell(DepthProfile(depth, ramp=ramp), speed=speed, stop=stop, step=h,
                   machine_fmu=d / "PkmFlex.fmu", process_fmu=d / "MillingForce.fmu",
                   machine_parameters=setup.machine_parameters(),
                   process_parameters=setup.process_parameters())
    last = slice(len(res.t) - 1 - m, len(res.t) - 1)
    prev = slice(len(res.t) - 1 - 2 * m, len(res.t) - 1 - m)
    x_cell, f_cell = res.deviation[last], res.force[last]
    t_last = res.t[last]
    # The rigid-tool force: MillingForce alone, dr = 0, same grid, last period.
    from cell import Slave
    mf = Slave(d / "MillingForce.fmu", "MillingForce")
    try:
        mf.set(setup.process_parameters())
        mf.fmu.setupExperiment(tolerance=None, startTime=0.0)
        mf.fmu.enterInitializationMode()
        mf.set({"n": speed})
        get_f, _, _, _ = mf.reals(FORCE_NAMES)
        _, put_ap, _, _ = mf.reals(["a_p"])
        put_ap([depth])
        mf.fmu.exitInitializationMode()
        n_rigid = 3 * m
        f_rigid = np.empty((n_rigid, 3))
        for k in range(n_rigid):
            f_rigid[k] = get_f()
            mf.fmu.fmi2DoStep(mf.fmu.component, k * h, h, 1)
    finally:
        mf.free()
    # Same spindle phase as the cell's last period: the cell's grid index of t_last[0]
    # modulo m (the spindle angle is Ω t in both).
    i0 = (len(res.t) - 1 - m) % m
    f_rigid = np.roll(f_rigid[2 * m:3 * m], -i0, axis=0)
    w = 2 * math.pi / tau
    K = max(1, int(harmonics_hz * tau))
    k = np.arange(1, K + 1)
    j = np.arange(m)
    E = np.exp(-1j * np.outer(k, j) * 2 * math.pi / m)       # DFT over the period
    Fk_samples = E @ f_rigid / m                              # (K, 3)
    kwh = k * w * h
    hold = (1 - np.exp(-1j * kwh)) / (1j * kwh)
    G, G0 = receptance(k / tau, setup, pkm)
    F0 = f_rigid.mean(axis=0)
    tt = j * h

    def synth(Fk):
        x = np.tile(G0 @ F0, (m, 1)).astype(complex)
        for i in range(K):
            x += 2 * np.outer(np.exp(1j * k[i] * w * tt), G[i] @ Fk[i])
        return x.real

    x_hold = synth(Fk_samples * hold[:, None])
    x_cont = synth(Fk_samples)
    ptp = np.ptp(x_cell, axis=0)

    def err(x):
        e = x_cell - x
        return dict(max_abs_m=np.max(np.abs(e), axis=0).tolist(),
                    of_ptp=(np.max(np.abs((x_cell - x_cell.mean(0)) - (x - x.mean(0))), axis=0)
                            / ptp).tolist(),
                    mean_rel=(np.abs(x_cell.mean(0) - x.mean(0)) / np.abs(x.mean(0))).tolist())

    # Surface location error: y when a tooth tip (z = 0) passes φ = 0 or π (φ_1 = Ω t;
    # with 2 teeth both walls are cut at the same instants of the tooth period).
    omega = 2 * math.pi * speed / 60
    sle = {}
    for name, phi in (("phi0", 0.0), ("phipi", math.pi)):
        tp = (phi / omega) % tau
        t_rel = (tp - t_last[0]) % tau
        sle[name] = dict(cell=float(np.interp(t_rel, tt, x_cell[:, 1], period=tau)),
                         frf=float(np.interp(t_rel, tt, x_hold[:, 1], period=tau)))
    return dict(speed=speed, depth=depth, m=m, h=h, periods=periods, harmonics=K,
                periodicity=float(np.max(np.abs(res.deviation[last] - res.deviation[prev]))),
                force_vs_rigid=float(np.max(np.abs(f_cell - f_rigid)) / np.max(np.abs(f_rigid))),
                ptp_m=ptp.tolist(), mean_m=x_cell.mean(0).tolist(),
                hold=err(x_hold), continuous=err(x_cont), sle=sle, wall=res.wall,
                t=t_last, x_cell=x_cell, x_hold=x_hold, x_cont=x_cont)


FORCE_NAMES = ["F_tool[1]", "F_tool[2]", "F_tool[3]"]


def lobe_critical_depth(speed, setup=Setup(), steps=320, pkm=PKM, guess=None, rel_tol=1e-7):
    """a_lim of the lobes to `rel_tol`: the secant method on ln|μ(a)| of pkm lobes
    --multiplier-at (the search of pkm lobes stops at 1e-3); returns (a_lim, chatter Hz)."""
    if guess is None:
        guess = lobes([speed], setup, steps=steps, pkm=pkm)["a_lim"][0]

    def g(a):
        mu, f = predicted_multiplier(speed, a, setup, steps=steps, pkm=pkm)
        return math.log(abs(mu)), f
    return _secant(g, 0.99 * guess, 1.01 * guess, rel_tol)


def _secant(g, a0, a1, rel_tol, max_iter=12):
    """Root of g(a)[0] by the secant method from a0, a1; returns (a, g(a)[1], evals)."""
    g0, g1 = g(a0), g(a1)
    evals = [(a0, g0[0]), (a1, g1[0])]
    for _ in range(max_iter):
        if g1[0] == g0[0]:
            break
        a2 = a1 - g1[0] * (a1 - a0) / (g1[0] - g0[0])
        a0, g0, a1 = a1, g1, a2
        g1 = g(a1)
        evals.append((a1, g1[0]))
        if abs(a1 - a0) <= rel_tol * abs(a1):
            break
    return a1, g1[1], evals


def cell_critical_depth(speed, m, derivatives="none", setup=Setup(edges=False), guess=None,
                        fmu_dir=None, rel_tol=2e-5, duration=0.3, settle=0.06):
    """The co-simulated critical depth at `speed` with h = τ/m: the depth where the
    growth rate ln|μ|/τ of the cell's Poincaré deviation (classify) changes sign, by the
    secant method on the measured growth rate (a bracketing bisection needs ~10 runs for
    the same 1e-3; ln|μ| is smooth and nearly linear in the depth near a_lim); returns
    (a_crit, chatter Hz, [(depth, growth)...], wall s)."""
    t0 = time.perf_counter()

    def g(a):
        r = run_point(speed, a, setup, m=m, derivatives=derivatives, fmu_dir=fmu_dir,
                      duration=duration, settle=settle)
        return r.result.growth_per_s, r.result.chatter_hz
    a, f, ev = _secant(g, 0.97 * guess, 1.03 * guess, rel_tol, max_iter=6)
    return a, f, ev, time.perf_counter() - t0


def _cell_critical_kw(kw):
    return cell_critical_depth(**kw)


def step_study(speed=9400.0, ms=(40, 80, 160, 320), derivatives=("none", "both"),
               setup=Setup(edges=False), lobe_steps=320, workers=None, fmu_dir=None,
               pkm=PKM, duration=0.3):
    """Item 3: the cell's critical depth at h = τ/m for each m and hold against the
    lobes' a_lim (to 1e-7), the relative error and the observed order
    log2(e(m/2) / e(m)). Rows (dicts)."""
    speed = snap_speed(speed, m=max(ms))[0]   # τ a whole number of ns for every m
    a_ref, f_ref, _ = lobe_critical_depth(speed, setup, steps=lobe_steps, pkm=pkm)
    jobs = [dict(speed=speed, m=m, derivatives=d, setup=setup, guess=a_ref, fmu_dir=fmu_dir,
                 duration=duration) for d in derivatives for m in ms]
    workers = workers or os.cpu_count() or 1
    with cf.ProcessPoolExecutor(max_workers=workers) as ex:
        res = list(ex.map(_cell_critical_kw, jobs))
    rows = []
    for j, (a, f, ev, wall) in zip(jobs, res):
        e = (a - a_ref) / a_ref
        rows.append(dict(rpm=speed, derivatives=j["derivatives"], m=j["m"],
                         h_us=tooth_period(speed) / j["m"] * 1e6, a_lobes_mm=a_ref * 1e3,
                         a_cell_mm=a * 1e3, rel_error=e, order=float("nan"),
                         f_lobes_hz=f_ref, f_cell_hz=f, runs=len(ev), wall_s=wall))
    for d in derivatives:
        rr = [r for r in rows if r["derivatives"] == d]
        for a, b in zip(rr, rr[1:]):
            if a["rel_error"] != 0 and b["rel_error"] != 0:
                b["order"] = math.log(abs(a["rel_error"] / b["rel_error"])) / math.log(
                    b["m"] / a["m"])
    return rows


def print_steps(rows, out=sys.stdout):
    out.write(f"{'hold':>6} {'m':>4} {'h [us]':>8} {'a_lobes mm':>11} {'a_cell mm':>11} "
              f"{'rel error':>10} {'order':>6} {'f cell':>8} {'runs':>4}\n")
    for r in rows:
        hold = "zoh" if r["derivatives"] == "none" else "deriv"
        out.write(f"{hold:>6} {r['m']:4d} {r['h_us']:8.3f} {r['a_lobes_mm']:11.6f} "
                  f"{r['a_cell_mm']:11.6f} {r['rel_error']:10.2e} {r['order']:6.2f} "
                  f"{r['f_cell_hz']:8.2f} {r['runs']:4d}\n")


def sweep(rpm, depths, setup=Setup(edges=False), workers=None, fmu_dir=None, **run_kw):
    """Item 1: the cell at every (speed, depth) of the grid, classified; rows (dicts)."""
    points = [dict(speed=n, depth=a, setup=setup, fmu_dir=fmu_dir, **run_kw)
              for n in rpm for a in depths]
    t0 = time.perf_counter()
    runs = run_many(points, workers=workers)
    wall = time.perf_counter() - t0
    rows = [dict(rpm=r.speed, depth_mm=r.depth * 1e3,
                 cell=("chatter" if r.result.chatter else "stable"), abs_mu=r.result.abs_mu,
                 growth_per_s=r.result.growth_per_s,
                 chatter_hz=(r.result.chatter_hz if r.result.chatter else float("nan")),
                 saturated=r.result.saturated, m=r.m, h_us=r.h * 1e6, wall_s=r.wall)
            for r in runs]
    return rows, wall


def plot_sweep(rows, lob, path, title):
    """The classified grid over the lobes (sd solid, zoa dashed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(11, 6.5), constrained_layout=True)
    rpm = np.array(lob["rpm"])
    top = max(r["depth_mm"] for r in rows) * 1.2
    a = np.array([x if x is not None else np.nan for x in lob["a_lim"]]) * 1e3
    z = np.array([x if x is not None else np.nan for x in lob["zoa_a_lim"]]) * 1e3
    ax.plot(rpm, a, "k-", lw=1.4, label="pkm lobes: semi-discretisation (m = 160)")
    ax.plot(rpm, z, "k--", lw=0.9, alpha=0.6, label="pkm lobes: zero-order approximation")
    flip = np.array([k == "flip" for k in lob["kind"]])
    if flip.any():
        ax.plot(rpm[flip], a[flip], ".", color="tab:purple", ms=3, label="flip (period doubling)")
    st = [r for r in rows if r["cell"] == "stable"]
    ch = [r for r in rows if r["cell"] == "chatter"]
    ax.scatter([r["rpm"] for r in st], [r["depth_mm"] for r in st], marker="o",
               facecolors="none", edgecolors="tab:green", s=28, label="cell: stable")
    sc = ax.scatter([r["rpm"] for r in ch], [r["depth_mm"] for r in ch], marker="x",
                    c=[r["chatter_hz"] for r in ch], cmap="autumn", s=30,
                    label="cell: chatter (colour: chatter frequency)")
    if ch:
        fig.colorbar(sc, ax=ax, label="cell chatter frequency [Hz]")
    ax.set(xlabel="spindle speed n [rpm]", ylabel="axial depth a_p [mm]", ylim=(0, top),
           xlim=(rpm[0], rpm[-1]), title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _common(ap):
    ap.add_argument("--fmu-dir", default=str(FMU_DIR), help="PkmFlex.fmu and MillingForce.fmu")
    ap.add_argument("--pkm", default=str(PKM), help="the pkm tool (for pkm lobes)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="cells run in parallel (one process each)")
    ap.add_argument("--zeta", type=float, default=MACHINE_PARAMETERS["damping.zeta"])
    ap.add_argument("--edges", action="store_true", help="keep MillingForce's edge "
                    "coefficients (default: K_te = K_re = K_ae = 0, the system of the lobes)")
    ap.add_argument("--steps", type=int, default=160, help="pkm lobes --steps")
    ap.add_argument("--out", default=str(ROOT / "out" / "chatter"))


def _floats(text):
    return [float(x) for x in text.split(",") if x.strip()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("agreement", help="item 2: the cell at factors of the lobes' a_lim")
    _common(p)
    p.add_argument("--speeds", default=",".join(f"{x:g}" for x in AGREEMENT_SPEEDS))
    p.add_argument("--factors", default="0.9,1.1")
    p = sub.add_parser("steps", help="item 3: critical depth against the step h = tau/m")
    _common(p)
    p.add_argument("--speed", type=float, default=9400.0)
    p.add_argument("--m", default="40,80,160,320")
    p.add_argument("--duration", type=float, default=0.6)
    p = sub.add_parser("forced", help="item 4: the forced response of a stable cut")
    _common(p)
    p.add_argument("--speed", type=float, default=30000.0)
    p.add_argument("--depth", type=float, default=0.1, help="mm")
    p = sub.add_parser("sweep", help="item 1: a classified grid over the lobes")
    _common(p)
    p.add_argument("--rpm", default="2000:12000:21", help="FROM:TO:COUNT")
    p.add_argument("--depths", default="0.02:0.2:10", help="FROM:TO:COUNT (mm)")
    p.add_argument("--duration", type=float, default=0.3)
    p = sub.add_parser("pose", help="item 5: one cut at two poses")
    _common(p)
    p.add_argument("--speed", type=float, default=9400.0)
    p.add_argument("--depth", type=float, default=0.13, help="mm")
    p.add_argument("--poses", default="30,140,280,0.164,0.163,0.163;35,135,285,0.164,0.163,0.163",
                   help="poses separated by ';' (deg, m)")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    setup = Setup(zeta=args.zeta, edges=args.edges)
    t0 = time.perf_counter()
    if args.cmd == "agreement":
        factors = _floats(args.factors)
        rows = agreement(_floats(args.speeds), factors, setup, steps=args.steps,
                         workers=args.workers, fmu_dir=args.fmu_dir, pkm=args.pkm)
        print(f"cell against pkm lobes --machine --zeta {args.zeta:g} --helix {HELIX_DEG:g} "
              f"(sd, m = {args.steps}); edge coefficients "
              f"{'kept' if args.edges else '0'}; h = min(10 us, tau/100) snapped to tau/m")
        print_agreement(rows)
        name = "agreement_" + "_".join(f"{f:g}" for f in factors) + ".csv"
        write_rows(rows, out / name)
        n_ok = sum(r["agrees"] for r in rows)
        err = max(abs(r["chatter_hz_error"]) for r in rows if r["cell"] == "chatter") \
            if any(r["cell"] == "chatter" for r in rows) else float("nan")
        wall = time.perf_counter() - t0
        print(f"{n_ok}/{len(rows)} runs classified as the lobes predict; largest chatter "
              f"frequency error {err * 100:.2f} %")
        print(f"{len(rows)} runs in {wall:.1f} s with {args.workers} workers: "
              f"{len(rows) / wall * 60:.1f} runs/min; one run {np.mean([r['wall_s'] for r in rows]):.2f} s "
              f"(0.4 s simulated)")
        print(f"wrote {out / name}")
    elif args.cmd == "steps":
        ms = [int(x) for x in args.m.split(",")]
        rows = step_study(args.speed, ms, setup=setup, workers=args.workers,
                          fmu_dir=args.fmu_dir, pkm=args.pkm, duration=args.duration)
        print(f"critical depth of the cell (secant on the Poincaré growth rate, "
              f"{args.duration:g} s per run) against the lobes (sd, m = 320, to 1e-7) at "
              f"{rows[0]['rpm']:.2f} rpm; zoh = force held, deriv = output derivatives "
              f"passed (F_tool and tool.v)")
        print_steps(rows)
        write_rows(rows, out / "steps.csv")
        print(f"{time.perf_counter() - t0:.1f} s; wrote {out / 'steps.csv'}")
    elif args.cmd == "forced":
        r = forced_response(args.speed, args.depth * 1e-3, setup, fmu_dir=args.fmu_dir,
                            pkm=args.pkm)
        print(f"forced response at {r['speed']:.0f} rpm, a_p = {r['depth'] * 1e3:g} mm, "
              f"h = {r['h'] * 1e6:g} us, {r['periods']} tooth periods "
              f"({r['periods'] * r['m'] * r['h']:g} s), {r['harmonics']} harmonics; edge "
              f"coefficients {'kept' if args.edges else '0'}")
        print(f"  last period vs the one before: {r['periodicity']:.2e} m; cell force vs "
              f"rigid-tool force: {r['force_vs_rigid']:.2e} of its peak")
        print("  mean deflection [um]: " + ", ".join(f"{x * 1e6:.4f}" for x in r["mean_m"])
              + "; peak-to-peak [um]: " + ", ".join(f"{x * 1e6:.4f}" for x in r["ptp_m"]))
        for key, label in (("hold", "FRF x force held over h"),
                           ("continuous", "FRF x continuous force")):
            e = r[key]
            print(f"  {label}: vibration error / peak-to-peak x {e['of_ptp'][0]:.2e} "
                  f"y {e['of_ptp'][1]:.2e} z {e['of_ptp'][2]:.2e}; mean error "
                  f"x {e['mean_rel'][0]:.2e} y {e['mean_rel'][1]:.2e} z {e['mean_rel'][2]:.2e}")
        sle = r["sle"]["phi0"]
        print(f"  surface location error (y when a tooth tip passes phi = 0 and pi): cell "
              f"{sle['cell'] * 1e6:.5f} um, FRF {sle['frf'] * 1e6:.5f} um "
              f"({abs(sle['cell'] - sle['frf']) / abs(sle['frf']):.2e})")
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(3, 1, figsize=(9, 8), constrained_layout=True, sharex=True)
        tt = (r["t"] - r["t"][0]) * 1e3
        for i, lab in enumerate("xyz"):
            ax[i].plot(tt, r["x_cell"][:, i] * 1e6, "k-", lw=1.5, label="cell")
            ax[i].plot(tt, r["x_hold"][:, i] * 1e6, "r--", lw=1, label="FRF x held force")
            ax[i].plot(tt, r["x_cont"][:, i] * 1e6, "b:", lw=1, label="FRF x continuous force")
            ax[i].set(ylabel=f"tool.deviation {lab} [um]")
            ax[i].grid(alpha=0.3)
        ax[0].legend(fontsize=8)
        ax[0].set_title(f"forced tool vibration over one tooth period, {r['speed']:.0f} rpm, "
                        f"a_p = {r['depth'] * 1e3:g} mm")
        ax[2].set(xlabel="time in the tooth period [ms]")
        fig.savefig(out / "forced.png", dpi=110)
        plt.close(fig)
        print(f"wrote {out / 'forced.png'}")
    elif args.cmd == "sweep":
        f0, f1, c = args.rpm.split(":")
        rpm = [snap_speed(x)[0] for x in np.linspace(float(f0), float(f1), int(c))]
        d0, d1, dc = args.depths.split(":")
        depths = list(np.linspace(float(d0), float(d1), int(dc)) * 1e-3)
        rows, wall = sweep(rpm, depths, setup, workers=args.workers, fmu_dir=args.fmu_dir,
                           duration=args.duration)
        lob = lobes(list(np.linspace(float(f0), float(f1), 201)), setup, steps=args.steps,
                    pkm=args.pkm)
        lob_at = lobes(rpm, setup, steps=args.steps, pkm=args.pkm)
        wrong = []
        for r in rows:
            i = rpm.index(r["rpm"])
            a = lob_at["a_lim"][i]
            r["a_lim_mm"] = a * 1e3 if a is not None else float("nan")
            r["lobes"] = "chatter" if a is not None and r["depth_mm"] > a * 1e3 else "stable"
            r["agrees"] = r["lobes"] == r["cell"]
            if not r["agrees"]:
                wrong.append(r)
        write_rows(rows, out / "sweep.csv")
        plot_sweep(rows, lob, out / "sweep.png",
                   f"milling cell vs pkm lobes --machine --zeta {args.zeta:g} --helix 30: "
                   f"{len(rows)} runs ({args.duration:g} s each after a 40 ms ramp)")
        n_ch = sum(r["cell"] == "chatter" for r in rows)
        print(f"{len(rows)} runs ({len(rpm)} speeds x {len(depths)} depths) in {wall:.1f} s "
              f"with {args.workers} workers: {len(rows) / wall * 60:.1f} runs/min, one run "
              f"{np.mean([r['wall_s'] for r in rows]):.2f} s; {n_ch} chatter, "
              f"{len(rows) - n_ch} stable; {len(rows) - len(wrong)}/{len(rows)} as the lobes")
        for r in wrong:
            print(f"  differs: {r['rpm']:.1f} rpm, {r['depth_mm']:.4f} mm "
                  f"(a_lim {r['a_lim_mm']:.4f} mm, depth/a_lim {r['depth_mm'] / r['a_lim_mm']:.3f}): "
                  f"cell {r['cell']}, |mu| {r['abs_mu']:.5f}")
        print(f"wrote {out / 'sweep.csv'}\nwrote {out / 'sweep.png'}")
    elif args.cmd == "pose":
        poses = [tuple(_floats(p)) for p in args.poses.split(";")]
        setups = [Setup(zeta=args.zeta, edges=args.edges, pose=p) for p in poses]
        speed = snap_speed(args.speed)[0]
        runs = run_many([dict(speed=speed, depth=args.depth * 1e-3, setup=st,
                              fmu_dir=args.fmu_dir) for st in setups], workers=args.workers)
        rows = []
        for p, st, r in zip(poses, setups, runs):
            lob = lobes([speed], st, steps=args.steps, pkm=args.pkm)
            mu, f = predicted_multiplier(speed, args.depth * 1e-3, st, steps=args.steps,
                                         pkm=args.pkm)
            a = lob["a_lim"][0]
            rows.append(dict(pose=",".join(f"{x:g}" for x in p), rpm=speed,
                             depth_mm=args.depth, a_lim_mm=a * 1e3,
                             lobes=("chatter" if args.depth * 1e-3 > a else "stable"),
                             lobes_abs_mu=abs(mu), lobes_hz=f,
                             cell=("chatter" if r.result.chatter else "stable"),
                             cell_abs_mu=r.result.abs_mu, cell_hz=r.result.chatter_hz))
        print(f"{'pose (deg, m)':>34} {'a_lim mm':>9} {'lobes':>8} {'|mu| lobes':>10} "
              f"{'cell':>8} {'|mu| cell':>10} {'f lobes':>8} {'f cell':>8}")
        for r in rows:
            print(f"{r['pose']:>34} {r['a_lim_mm']:9.5f} {r['lobes']:>8} "
                  f"{r['lobes_abs_mu']:10.6f} {r['cell']:>8} {r['cell_abs_mu']:10.6f} "
                  f"{r['lobes_hz']:8.2f} {r['cell_hz']:8.2f}")
        write_rows(rows, out / "pose.csv")
        print(f"at {speed:.1f} rpm, a_p = {args.depth:g} mm; wrote {out / 'pose.csv'}")


if __name__ == "__main__":
    main()
