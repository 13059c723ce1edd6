"""The milling cell (MILLING.md Sec. 5) through our fmpy master (cell.py) and through
libcosim (cell_libcosim.py, from MillingCell.ssp).

- libcosim and our master in libcosim's order (Jacobi, zero-order hold) give the same
  numbers: the two FMUs receive the same calls with the same doubles, so the runs are
  the same sequence of IEEE operations; the tolerance is 1e-12 of the peak (round-off
  level; measured: 0, bit for bit).
- A cut with zero depth makes no force and leaves the machine at rest.
- In a stable cut the vibration settles to the tooth period, the regenerative chip
  thickness h = f_z sin φ + [x(t) − x(t − τ)] sin φ + ... becomes the rigid-tool one, and
  the force averaged over whole revolutions is the closed form of MILLING.md Sec. 3
  (slotting): F̄_x = −N a_p (K_rc f_z / 4 + K_re / π), F̄_y = N a_p (K_tc f_z / 4 + K_te / π).
- The coupling error falls like h with zero-order hold and faster with the derivatives
  passed (MILLING.md Sec. 5), against a run at h/8 with first-order hold.
"""
import numpy as np
from fmpy import read_model_description

import cell_libcosim
import pytest
from cell import PROCESS_FMU, DepthProfile, difference, package_ssp, require_fmus, run_cell
from pkmfmu import tmpdir


@pytest.fixture(scope="module")
def ssp():
    """MillingCell.ssp packaged from the built FMUs into a fresh directory."""
    return package_ssp(tmpdir())


def start(name):
    md = read_model_description(str(PROCESS_FMU))
    v = next(x for x in md.modelVariables if x.name == name)
    return {"Real": float, "Integer": int}.get(v.type, str)(v.start)


def tooth_period():
    return 60.0 / (start("teeth") * start("n"))


def test_libcosim_and_our_master_agree(ssp):
    """A cut ramped in over 2 ms, 10 ms at h = 1e-5, in both masters."""
    require_fmus()
    profile = DepthProfile(1e-4, ramp=0.002)
    lc = cell_libcosim.run_ssp(ssp, profile, stop=0.01, step=1e-5)
    ours = run_cell(profile, stop=0.01, step=1e-5, order="jacobi", derivatives="none")
    # The override manipulator set a_p(t_k) for the step from t_k, as our master did.
    np.testing.assert_array_equal(lc.extra["a_p_seen"], [profile(t) for t in ours.t[:-1]])
    d = difference(lc, cell_libcosim.align(ours, lc))
    assert np.max(np.abs(lc.force)) > 0.1          # a real cut
    assert d["deviation"][1] <= 1e-12, d
    assert d["force"][1] <= 1e-12, d


def test_zero_depth_makes_no_force():
    require_fmus()
    r = run_cell(0.0, stop=0.005, step=1e-5)
    assert np.all(r.force == 0.0)
    assert np.max(np.abs(r.deviation)) < 1e-15


def test_mean_force_of_a_stable_cut_is_the_rigid_tool_force():
    """a_p = 0.1 mm from t = 0 for 0.5 s; the force averaged over 100 tooth periods.
    While the start-up vibration decays it still lifts the edge out of the thin chip
    at the tooth exit (φ → π in down-milling), and the mean is off (measured: +1.0 % in
    x, -0.9 % in y over [0.1, 0.2) s); once the response is tooth-periodic,
    h = f_z sin φ and the mean is the oracle's (measured over [0.4, 0.5) s: +0.05 % in
    x, -0.05 % in y). Tolerance
    0.3 %: the rectangle-rule mean of a force with near-jumps at tooth entry and exit
    sampled at h = τ/100, and what is left of the transient."""
    require_fmus()
    assert start("immersion") == 1.0 and start("feed_angle") == 0.0   # slotting along x
    a_p, tau = 1e-4, tooth_period()
    N, f_z = start("teeth"), start("f_z")
    oracle = np.array([-N * a_p * (start("K_rc") * f_z / 4 + start("K_re") / np.pi),
                       N * a_p * (start("K_tc") * f_z / 4 + start("K_te") / np.pi)])
    r = run_cell(DepthProfile(a_p), stop=0.5, step=1e-5)

    def mean(t0, t1):
        sel = (r.t >= t0 - 1e-9) & (r.t < t1 - 1e-9)
        assert abs(np.count_nonzero(sel) * 1e-5 / tau - round((t1 - t0) / tau)) < 1e-9
        assert np.all(np.any(r.force[sel] != 0, axis=1))   # always in the cut
        return r.force[sel, :2].mean(axis=0)

    early, late = mean(0.1, 0.2) / oracle - 1, mean(0.4, 0.5) / oracle - 1
    print(f"mean force / oracle - 1: {100 * early} % over [0.1, 0.2) s, {100 * late} % "
          f"over [0.4, 0.5) s")
    assert np.all(np.abs(late) < 0.5 * np.abs(early))   # converging as the vibration decays
    np.testing.assert_allclose(late, 0.0, atol=0.003)


def test_coupling_error_falls_with_the_step():
    """Zero-order hold (the machine-first order) at h = 4e-5, 2e-5, 1e-5 against the same
    master at h = 1.25e-6; first-order hold (derivatives "both") against the same
    reference. Both converge to the same solution. Measured (a_p = 0.1 mm from t = 0,
    10 ms): zero-order hold errors 5.4e-7, 1.3e-7, 5.6e-8 m (orders 2.1, 1.2); the
    first-order hold is no better here (errors 1.4e-6, 5.4e-7, 2.7e-7 m, order ≈ 1.1):
    the edge force enters and leaves within the helix lag (≈ 18 µs at 0.1 mm, comparable
    to h), so the force has near-jumps that a linear extrapolation overshoots, and the
    h² of MILLING.md Sec. 5 is reached only for h well below that lag."""
    require_fmus()
    profile, stop = DepthProfile(1e-4), 0.01
    ref = run_cell(profile, stop=stop, step=1.25e-6, derivatives="none")
    errs = {}
    for derivatives in ("none", "both"):
        errs[derivatives] = []
        for h in (4e-5, 2e-5, 1e-5):
            r = run_cell(profile, stop=stop, step=h, derivatives=derivatives)
            idx = np.searchsorted(ref.t, r.t)
            assert np.all(np.abs(ref.t[idx] - r.t) < 1e-12)
            errs[derivatives].append(np.max(np.abs(r.deviation[:, :2] - ref.deviation[idx, :2])))
    amplitude = np.max(np.abs(ref.deviation[:, :2]))
    print(f"errors against h = 1.25e-6 (vibration up to {amplitude:.3g} m): {errs}")
    zoh, foh = np.array(errs["none"]), np.array(errs["both"])
    orders = np.log2(zoh[:-1] / zoh[1:])
    assert np.all(orders > 0.8), orders          # at least first order
    assert np.all(np.log2(foh[:-1] / foh[1:]) > 0.8), foh
    assert zoh[-1] < 1e-2 * amplitude             # h = 1e-5 resolves the cut


def regeneration(r, window=0.02):
    """rms over the first and the last `window` s of |x(t) − x(t − τ)| (x, y of the
    deviation): the regenerative chip-thickness modulation, zero in a tooth-periodic
    (stable) cut."""
    m = int(round(tooth_period() / (r.t[1] - r.t[0])))
    d = r.deviation[m:, :2] - r.deviation[:-m, :2]
    t = r.t[m:]
    rms = lambda sel: float(np.sqrt(np.mean(np.sum(d[sel] ** 2, axis=1))))  # noqa: E731
    return rms(t < t[0] + window), rms(t > t[-1] - window)


def test_default_cut_is_stable_and_a_deeper_one_chatters(ssp):
    """MillingCell.ssp as written (its a_p from t = 0, DefaultExperiment stop), in
    libcosim: the regenerative modulation decays, by more than 10 over the 0.1 s
    (measured: 2.3 µm rms in the first 20 ms, 0.10 µm in the last, at a_p = 0.1 mm;
    it halves about every 20 ms). The same cell at 0.5 mm chatters (10.7 µm growing to
    36 µm, the tool out of the cut most of the time): the criterion can fail. (With h = 1e-5 and zero-order hold the cell's limit at 30,000 rpm lies
    between 0.2 and 0.25 mm.)"""
    require_fmus()
    from lxml import etree
    import zipfile
    with zipfile.ZipFile(ssp) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    stop = float(ssd.find("ssd:DefaultExperiment", ns).get("stopTime"))
    r = cell_libcosim.run_ssp(ssp, stop=stop, step=1e-5)
    first, last = regeneration(r)
    print(f"default cut (a_p = {r.a_p[0] * 1e3:.3g} mm): |x - x_tau| rms {first:.3g} -> {last:.3g} m")
    assert last < 0.1 * first
    deep = cell_libcosim.run_ssp(ssp, depth=5e-4, stop=stop, step=1e-5)
    first, last = regeneration(deep)
    print(f"a_p = 0.5 mm: |x - x_tau| rms {first:.3g} -> {last:.3g} m")
    assert last > first


def test_the_command_writes_the_csv_and_the_plot(capsys):
    """`cell.py --depth 0.1 --stop 0.01 --out DIR`: the CSV holds the run (same numbers as
    run_cell with the same options) and the PNG is written; the machine's modes come
    from `pkm machine-modes --json`."""
    require_fmus()
    import pathlib
    import cell
    out = pathlib.Path(tmpdir())
    cell.main(["--depth", "0.1", "--stop", "0.01", "--step", "1e-5", "--ramp", "0.002",
               "--out", str(out)])
    data = np.genfromtxt(out / "cell.csv", delimiter=",", names=True)
    assert data.dtype.names == ("time", "tooldeviation1", "tooldeviation2", "tooldeviation3",
                                "F_tool1", "F_tool2", "F_tool3", "a_p")
    r = run_cell(DepthProfile(1e-4, ramp=0.002), stop=0.01, step=1e-5)
    np.testing.assert_array_equal(data["time"], r.t)
    np.testing.assert_array_equal(data["F_tool2"], r.force[:, 1])
    np.testing.assert_array_equal(data["a_p"], r.a_p)
    assert (out / "cell.png").stat().st_size > 10_000
    assert "simulated s per wall s" in capsys.readouterr().out
