"""Chatter in the time domain (chatter.py): the milling cell against `pkm lobes
--machine` for the same machine (damping.zeta = 0.02, pose q_a0) and cut (MillingForce's
default: 2 teeth, D = 2 mm, helix 30°, slotting, down-milling, Al7075 cutting
coefficients; the edge coefficients set to 0, see chatter.EDGE_COEFFICIENTS).

The references are computed by code the cell does not use: the lobes and the Floquet
multipliers by semi-discretisation of the linearised delay equation (crates/milling
stability, m = 160) on the tool-point state-space model of `pkm frf`; the forced
response from the receptance G(ω) of `pkm frf`.
"""
import math

import numpy as np
import pytest

import chatter
from cell import require_fmus

SETUP = chatter.Setup(edges=False)


@pytest.fixture(scope="module")
def lobe_9400():
    n = chatter.snap_speed(9400.0)[0]
    lob = chatter.lobes([n], SETUP)
    return n, lob["a_lim"][0], lob["chatter_hz"][0]


def test_classifier_on_a_known_stable_and_a_known_chattering_cut(lobe_9400):
    """Far from the boundary (0.5 and 2 × a_lim at 9400 rpm): the classification must
    be stable and chatter, and the multiplier of the Poincaré deviation must be the
    lobes' one at that depth (|μ| to 1 %; measured: see the report)."""
    require_fmus()
    n, a_lim, _ = lobe_9400
    # At 2 a_lim the cut is unstable from half-way up the ramp: a short ramp and settle.
    runs = chatter.run_many([dict(speed=n, depth=0.5 * a_lim, setup=SETUP, duration=0.2),
                             dict(speed=n, depth=2.0 * a_lim, setup=SETUP, duration=0.2,
                                  ramp=0.01, settle=0.01)], progress=False)
    stable, unstable = (r.result for r in runs)
    assert not stable.chatter and unstable.chatter
    for f, c in zip((0.5, 2.0), (stable, unstable)):
        mu, _ = chatter.predicted_multiplier(n, f * a_lim, SETUP)
        assert abs(c.abs_mu - abs(mu)) <= 1e-2 * abs(mu), (f, c.mu, mu)
        print(f'{f} a_lim: |mu| cell {c.abs_mu:.6f}, lobes {abs(mu):.6f}')
    # Far above a_lim the deviation grows out of the linear range (1 µm) within the run;
    # far below it decays.
    assert unstable.saturated and not stable.saturated
    assert stable.deviation_end < 0.5 * stable.deviation_start


@pytest.mark.parametrize("speed", [5400.0, 9400.0])
def test_agreement_with_the_lobes_at_0_9_and_1_1_a_lim(speed):
    """Item 2 at two speeds (two lobes: 5400 rpm on the lobe of the 100 Hz y mode,
    9400 rpm on the last lobe of the 121 Hz x mode): stable at 0.9 a_lim, chatter at
    1.1 a_lim with h = min(10 µs, τ/100); chatter frequency within 2 % of the lobes';
    the growth rate ln|μ|/τ within 25 % of the lobes' at the same depth."""
    require_fmus()
    rows = chatter.agreement([speed], (0.9, 1.1), SETUP, duration=0.25)
    assert [r["cell"] for r in rows] == ["stable", "chatter"], rows
    chat = rows[1]
    assert abs(chat["chatter_hz_error"]) <= 0.02, chat
    for r in rows:
        g, g_ref = r["cell_growth_per_s"], r["lobes_growth_per_s"]
        assert abs(g - g_ref) <= 0.25 * abs(g_ref), r


def test_forced_response_of_a_stable_cut_is_the_frf_times_the_rigid_tool_force():
    """Item 4: the default cut (edge coefficients kept) at 30,000 rpm, 0.1 mm (a_lim
    0.70 mm), 1 s: once the vibration is tooth-periodic the chip is the nominal one, so
    the force is the rigid-tool force (MillingForce alone, dr = 0) and the vibration is
    G(0) F_0 + Σ 2 Re[G(kω) F_k e^{ikωt}] with G from pkm frf and F_k the harmonics of
    the force held over each step. Measured: 2.0e-4 of the peak-to-peak (x, y), the mean
    deflection 1.8e-4 (x), the surface location error 4.4e-5. Tolerance 1 % (the
    issue); without the hold factor the error is 2 % of the peak-to-peak (the hold is
    a delay of h/2), which this test must see."""
    require_fmus()
    r = chatter.forced_response(30000.0, 1e-4, chatter.Setup(edges=True))
    assert r["periodicity"] < 1e-3 * max(r["ptp_m"][:2])        # the transient has died
    assert r["force_vs_rigid"] < 1e-4
    for i in (0, 1):
        assert r["hold"]["of_ptp"][i] < 0.01, r["hold"]
        assert r["hold"]["mean_rel"][i] < 0.01, r["hold"]
        assert r["continuous"]["of_ptp"][i] > 0.01, r["continuous"]
    sle = r["sle"]["phi0"]
    assert abs(sle["cell"] - sle["frf"]) < 0.01 * abs(sle["frf"])


def test_step_size_order_of_the_critical_depth():
    """Item 3 on a short case (9400 rpm, force held): the cell's critical depth at
    h = τ/40 and τ/80 against the lobes' a_lim (sd, m = 320, to 1e-7). Measured:
    +5.1e-3 and +1.1e-3 (order 2.2; at m = 160, 320 the error reaches the 2e-4 floor
    of the growth-rate measurement). Checks: the error at m = 40 is above 1e-3 and at
    most 1 %, and halving h divides it by more than 2 (at least first order)."""
    require_fmus()
    speed = chatter.snap_speed(9400.0, m=320)[0]
    a_ref, _, _ = chatter.lobe_critical_depth(speed, SETUP, steps=320)
    e = {}
    for m in (40, 80):
        a, _, _, _ = chatter.cell_critical_depth(speed, m, "none", SETUP, guess=a_ref,
                                                 duration=0.6, settle=0.06)
        e[m] = (a - a_ref) / a_ref
    assert 1e-3 < abs(e[40]) < 1e-2, e
    assert abs(e[80]) < abs(e[40]) / 2, e
