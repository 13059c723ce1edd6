"""The tool-point FRF of `pkm frf` against the FMU: PkmFlex.fmu is driven through fmpy
with a random F_tool (0.1 N rms, linear range), the FRF is estimated from tool.r minus its
initial value with the H1 estimator (Welch: Hann window, 50 % overlap) and compared with
`pkm frf --json` at the same frequencies.

The FMU holds each input over its communication step (zero-order hold) and tool.r is read
at the end of the step, so the sampled data follow the exact discretisation of the
continuous model: G_d(z) = sum_k R_k (exp(l_k h) - 1) / l_k / (z - exp(l_k h)) + conj,
z = exp(i w h), from the poles l_k and residues R_k that `pkm frf --json` reports (the
test first checks that these modes reproduce its direct-solve G(iw) on the same grid). At
h = 4e-4 the hold and the one-step delay change G by up to 90 degrees below 1.2 kHz, so the
comparison uses G_d (exact), not G.

H1 statistics: at coherence g2 the random error of |H1| is about
sqrt((1 - g2) / (2 n_d g2)) for n_d averages; in this noise-free simulation 1 - g2 is the
leakage of the response memory (time constant 1/(zeta w) of the lightly damped modes) into
each segment, so the error at a given coherence falls only with the total record length
over that time constant. 1 % wherever g2 > 0.99 needs about 400 s of simulated time per
input direction at damping.zeta = 0.1 (at 0.05 the worst bins stay at 1.2 %), which the
linearized method runs in about 8 s each; h = 4e-4 halves the steps of h = 2e-4 (the exact
hold correction makes the step size no source of error). Radau (about 1 ms per step) runs
0.4 s: its time response is compared with that of the pkm frf model, and its H1 with the
model's H1 on the same record (the estimator is linear in the output, so its own errors
cancel).
"""
import json
import time

import numpy as np
from fmpy.fmi2 import fmi2Real, fmi2True, fmi2ValueReference

from pkmfmu import TOOL_R, Driver, pkm

ZETA = 0.1       # damping.zeta of the links (both sides)
H = 4e-4         # communication step (s): Nyquist 1.25 kHz
NPER = 4096      # Welch segment (1.64 s, 0.61 Hz resolution)
BAND = (5.0, 1200.0)  # Hz: the servo modes (34-37 Hz) and the link modes up to 866 Hz
RMS = 0.1        # N


def frf_json():
    """pkm frf --json on the Welch frequencies k / (NPER H), k = 0 .. NPER/2."""
    nf = NPER // 2 + 1
    fs = 1.0 / H
    out = pkm("frf", "--json", "--zeta", str(ZETA), "--spacing", "linear", "--from", "0",
              "--to", repr(fs / 2), "--points", str(nf))
    d = json.loads(out)
    f = np.array(d["frequency_hz"])
    g = np.array(d["receptance"]["re"]) + 1j * np.array(d["receptance"]["im"])
    return d, f, g


def modal_terms(d):
    """(pole, residue) of every pole, conjugates included."""
    terms = []
    for m in d["modes"]:
        lam = complex(*m["pole"])
        r = np.array(m["residue"]["re"]) + 1j * np.array(m["residue"]["im"])
        terms.append((lam, r))
        if m["oscillatory"]:
            terms.append((lam.conjugate(), r.conj()))
    return terms


def continuous(terms, f):
    s = 2j * np.pi * f
    return sum((1.0 / (s - lam))[:, None, None] * r for lam, r in terms)


def discrete(terms, f, h):
    """Exact zero-order-hold discretisation of the modal model, on the unit circle."""
    z = np.exp(2j * np.pi * f * h)
    out = 0
    for lam, r in terms:
        e = np.exp(lam * h)
        out = out + ((e - 1.0) / lam / (z - e))[:, None, None] * r
    return out


def simulate_model(terms, force, h, tail=20000):
    """Response of the exact discrete model to the held inputs `force` (n x m, columns =
    F_tool components used): y_k at the communication points, by zero-padded FFT."""
    n, m = force.shape
    npad = 1 << int(np.ceil(np.log2(n + tail)))
    f = np.fft.rfftfreq(npad, h)
    gd = discrete(terms, f, h)
    fk = np.fft.rfft(force, n=npad, axis=0)
    y = np.fft.irfft(np.einsum("kij,kj->ki", gd[:, :, :m], fk), n=npad, axis=0)
    return y[:n]


def welch_h1(force, y, nper):
    """H1 = S_yf S_ff^-1 (Welch: periodic Hann window, 50 % overlap, no detrending) and
    the (multiple) coherence of each output; force n x m, y n x 3."""
    win = np.hanning(nper + 1)[:-1]
    hop = nper // 2
    nseg = (len(force) - nper) // hop + 1
    m = force.shape[1]
    nf = nper // 2 + 1
    sff = np.zeros((nf, m, m), complex)
    syf = np.zeros((nf, 3, m), complex)
    syy = np.zeros((nf, 3))
    for s in range(nseg):
        a = s * hop
        fw = np.fft.rfft(force[a:a + nper] * win[:, None], axis=0)
        yw = np.fft.rfft(y[a:a + nper] * win[:, None], axis=0)
        sff += np.einsum("ki,kj->kij", fw, fw.conj())
        syf += np.einsum("ki,kj->kij", yw, fw.conj())
        syy += np.abs(yw) ** 2
    h1 = np.einsum("kij,kjl->kil", syf, np.linalg.inv(sff))
    coh = np.real(np.einsum("kij,kij->ki", h1, syf.conj())) / syy
    return np.fft.rfftfreq(nper, H), h1, coh, nseg


def run_fmu(method, force, columns):
    """Steps the FMU with F_tool[columns] = force rows (held over each step); returns
    tool.r minus its initial value at every communication point before each step."""
    drv = Driver().init({"solver.method": method, "damping.zeta": ZETA})
    fmu, c = drv.fmu, drv.fmu.component
    vin = (fmi2ValueReference * 3)(*[drv.vr[f"F_tool[{i}]"] for i in (1, 2, 3)])
    vout = (fmi2ValueReference * 3)(*[drv.vr[x] for x in TOOL_R])
    val, out = (fmi2Real * 3)(), (fmi2Real * 3)()
    n = len(force)
    y = np.empty((n + 1, 3))
    fmu.fmi2GetReal(c, vout, 3, out)
    y[0] = out
    for k in range(n):
        for j, col in enumerate(columns):
            val[col] = force[k, j]
        fmu.fmi2SetReal(c, vin, 3, val)
        fmu.fmi2DoStep(c, k * H, H, fmi2True)
        fmu.fmi2GetReal(c, vout, 3, out)
        y[k + 1] = out
    warnings = [m for (s, cat, m) in drv.messages if s >= 1]
    drv.free()
    assert not warnings, warnings[:3]
    return y[:-1] - y[0]


def test_pkm_frf_modes_reproduce_its_direct_solve():
    d, f, g = frf_json()
    gm = continuous(modal_terms(d), f)
    err = np.max(np.abs(gm - g)) / np.max(np.abs(g))
    print(f"pkm frf: mode sum vs direct solve on {len(f)} frequencies: {err:.2e}")
    assert err < 1e-9


def test_linearized_fmu_h1_matches_pkm_frf():
    start = time.perf_counter()
    d, f, g = frf_json()
    terms = modal_terms(d)
    gd = discrete(terms, f, H)
    n = int(round(400.0 / H))  # 400 s of simulated time per input direction
    band = (f >= BAND[0]) & (f <= BAND[1])
    h1 = np.zeros_like(gd)
    coh = np.zeros(gd.shape)
    for col in range(3):
        force = RMS * np.random.default_rng(16 + col).standard_normal((n, 1))
        y = run_fmu(2, force, [col])
        fh, hc, cc, nseg = welch_h1(force, y, NPER)
        assert np.allclose(fh, f, rtol=1e-12, atol=1e-9)
        h1[:, :, col] = hc[:, :, 0]
        coh[:, :, col] = cc
        # The time response (first 2^17 steps) is that of the exact discrete model of
        # pkm frf's modes.
        head = 1 << 17
        ym = simulate_model([(lam, r[:, col:col + 1]) for lam, r in terms], force[:head], H)
        dy = np.max(np.abs(y[:head] - ym)) / np.max(np.abs(ym))
        print(f"F_tool[{col + 1}]: {n} steps, {nseg} segments; time response vs model {dy:.2e}")
        # Both sides are central-difference linearisations of the same model.
        assert dy < 1e-7
    wall = time.perf_counter() - start
    zoh = gd[band] / g[band]
    print(f"hold and delay at h = {H}: |G_d/G| {np.min(np.abs(zoh)):.3f} .. "
          f"{np.max(np.abs(zoh)):.3f}, phase down to {np.degrees(np.min(np.angle(zoh))):.1f} deg "
          f"in {BAND[0]} .. {BAND[1]} Hz")
    dominant = [m["frequency_hz"] for m in d["modes"] if m["frequency_hz"] < BAND[1]]
    for i in range(3):
        for j in range(3):
            ok = band & (coh[:, i, j] > 0.99)
            ratio = h1[ok, i, j] / gd[ok, i, j]
            mag = np.max(np.abs(np.abs(ratio) - 1.0))
            ph = np.max(np.abs(np.degrees(np.angle(ratio))))
            print(f"G_{'xyz'[i]}{'xyz'[j]}: coherence > 0.99 on {ok[band].mean() * 100:.1f} % "
                  f"of {BAND[0]:.0f} .. {BAND[1]:.0f} Hz; worst |H1/G_d| - 1 = {mag * 100:.3f} %, "
                  f"phase {ph:.3f} deg")
            assert mag < 0.01 and ph < 2.0, (i, j, mag, ph)
            # The band with coherence > 0.99 covers the modes that dominate G.
            assert ok[band].mean() > 0.99
            for fm in dominant:
                k = int(np.argmin(np.abs(f - fm)))
                assert coh[k, i, j] > 0.99, (i, j, fm, coh[k, i, j])
    print(f"linearized: {3 * n} steps and the estimates in {wall:.1f} s")


def test_radau_fmu_matches_the_pkm_frf_model():
    d, _, _ = frf_json()
    terms = modal_terms(d)
    n = int(round(0.4 / H))
    force = RMS * np.random.default_rng(3).standard_normal((n, 3))
    start = time.perf_counter()
    y = run_fmu(1, force, [0, 1, 2])
    wall = time.perf_counter() - start
    ym = simulate_model(terms, force, H)
    dy = np.max(np.abs(y - ym)) / np.max(np.abs(ym))
    nper = 128
    f, h_fmu, coh, nseg = welch_h1(force, y, nper)
    _, h_model, _, _ = welch_h1(force, ym, nper)
    band = (f >= BAND[0]) & (f <= BAND[1])
    worst_mag, worst_ph, share = 0.0, 0.0, []
    for i in range(3):
        ok = band & (coh[:, i] > 0.99)
        share.append(ok[band].mean())
        ratio = h_fmu[ok, i, :] / h_model[ok, i, :]
        worst_mag = max(worst_mag, np.max(np.abs(np.abs(ratio) - 1.0)))
        worst_ph = max(worst_ph, np.max(np.abs(np.degrees(np.angle(ratio)))))
    gd = discrete(terms, f, H)
    ok = band[:, None] & (coh > 0.99)
    rel = np.abs(h_fmu - gd) / np.abs(gd)
    direct = np.median(rel[ok[:, :, None].repeat(3, axis=2)])
    print(f"radau: {n} steps in {wall:.1f} s; time response vs model {dy:.2e}; H1 (3 inputs, "
          f"{nseg} segments of {nper} steps) vs the model's H1 on the same record: "
          f"{worst_mag * 100:.4f} %, {worst_ph:.4f} deg where the multiple coherence > 0.99 "
          f"({min(share) * 100:.0f} % of the band); against G_d this short record's H1 is off by "
          f"{direct * 100:.1f} % (median; the estimator's own error)")
    # Radau's tolerances (rtol 1e-6, atol 1e-10 on a motion of about 1 um) allow ~1e-4.
    assert dy < 1e-4
    assert worst_mag < 0.01 and worst_ph < 2.0
    assert min(share) > 0.5
