"""Toolpaths (tests/fmpy/toolpath.py): the segments against their closed forms, the
speed profile against finite differences, the servo's tracking error along a straight
and a circular segment against the README's statement (e ≈ A·a, A the acceleration
compliance measured on the path's own straight acceleration phases), a toolpath run with
the cell cutting and its FMU state round trip (bit for bit), bad toolpaths and a path
that leaves the workspace (errors that name what is wrong)."""
import math

import numpy as np
import pytest

import toolpath as tp

CORNER = {"feed": 300, "acceleration": 0.05, "segments": [
    {"G": 1, "to": [1, 0, 0]},
    {"G": 3, "to": [2, 1, 0], "center": [0, 1]},
    {"G": 1, "to": [2, 2, 0]}]}


def test_segments_follow_their_closed_forms():
    segs, acc = tp.parse(CORNER)
    assert acc == 0.05 and [s.kind for s in segs] == [1, 3, 1]
    arc = segs[1]
    assert arc.length == pytest.approx(math.pi / 2 * 1e-3, rel=1e-15)
    for s in np.linspace(0, arc.length, 7):
        p, u = arc.point(s)
        assert np.hypot(p[0] - 1e-3, p[1] - 1e-3) == pytest.approx(1e-3, rel=1e-14)
        assert abs(np.dot(u[:2], p[:2] - 1e-3)) < 1e-18          # tangent ⟂ radius
    np.testing.assert_allclose(arc.point(arc.length)[0], [2e-3, 1e-3, 0], atol=1e-18)
    np.testing.assert_allclose(arc.point(0)[1], [1, 0, 0], atol=1e-15)   # continues G1
    # the same end points clockwise: three quarters of the circle
    cw = tp.parse({"feed": 300, "start": [1, 0, 0], "segments": [
        {"G": 2, "to": [2, 1, 0], "center": [0, 1]}]})[0][0]
    assert cw.length == pytest.approx(1.5 * math.pi * 1e-3, rel=1e-15)
    full = tp.parse({"feed": 300, "segments": [
        {"G": 3, "to": [0, 0, 0], "center": [0.5, 0]}]})[0][0]
    assert full.length == pytest.approx(math.pi * 1e-3, rel=1e-15)


def test_the_speed_profile_is_the_derivative_of_the_position():
    segs, acc = tp.parse(CORNER)
    m = tp.Motion(segs, acc, teeth=2, speed=30000.0, dwell=0.01)
    # one block (the arc joins both lines tangentially): ramps of v/a = 0.1 s
    assert len(m.blocks) == 1
    length = 2e-3 + math.pi / 2 * 1e-3
    assert m.length == pytest.approx(length, rel=1e-15)
    v = 5e-3
    assert m.stop == pytest.approx(0.02 + 2 * v / acc + (length - v * v / acc) / v, rel=1e-12)
    np.testing.assert_allclose(m.state(m.stop)[0], [2e-3, 2e-3, 0], atol=1e-18)
    h = 1e-6
    for t in np.linspace(0.0, m.stop, 101)[1:-1]:
        p, vel, u, s = m.state(t)
        fd = (m.state(t + h)[0] - m.state(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(vel, fd, atol=2e-9)
        assert np.linalg.norm(vel) <= v * (1 + 1e-12)
        r, rate, f_z, psi = m.at(t)
        assert f_z == pytest.approx(np.linalg.norm(vel) * 60 / (2 * 30000.0), rel=1e-12)
        assert psi == pytest.approx(math.atan2(u[1], u[0]), abs=1e-15)


def test_a_corner_stops_and_a_short_block_is_a_triangle():
    segs, acc = tp.parse({"feed": 300, "acceleration": 0.05, "segments": [
        {"G": 1, "to": [0.1, 0, 0]}, {"G": 1, "to": [0.1, 0.1, 0]}]})
    m = tp.Motion(segs, acc, 2, 30000.0, dwell=0.0)
    assert len(m.blocks) == 2
    t_ramp = math.sqrt(1e-4 / acc)            # 0.1 mm at 0.05 m/s²: never at full feed
    assert m.blocks[0][1] == pytest.approx(2 * t_ramp, rel=1e-14)
    assert np.linalg.norm(m.state(2 * t_ramp)[1]) < 1e-15      # at rest in the corner


@pytest.mark.parametrize("spec, words", [
    ({"feed": 300, "segments": []}, "no segment"),
    ({"feed": 300, "segments": [{"G": 4, "to": [1, 0, 0]}]}, "segment 1: G = 4"),
    ({"feed": 0, "segments": [{"G": 1, "to": [1, 0, 0]}]}, "segment 1: feed F = 0"),
    ({"segments": [{"G": 1, "to": [1, 0, 0]}]}, "segment 1: feed F = None"),
    ({"feed": 300, "segments": [{"G": 1, "to": [1, 0]}]}, "segment 1: to"),
    ({"feed": 300, "segments": [{"G": 1, "to": [1, 0, float("nan")]}]}, "segment 1: to"),
    ({"feed": 300, "segments": [{"G": 1, "to": [1, 0, 0]}, {"G": 1, "to": [1, 0, 0]}]},
     "segment 2: a line of length 0"),
    ({"feed": 300, "segments": [{"G": 2, "to": [2, 0, 0], "center": [0, 1]}]},
     "segment 1: the end is"),
    ({"feed": 300, "segments": [{"G": 3, "to": [0, 0, 1], "center": [0, 1]}]},
     "segment 1: an arc keeps z"),
    ({"feed": 300, "acceleration": -1, "segments": [{"G": 1, "to": [1, 0, 0]}]},
     "acceleration = -1"),
])
def test_bad_toolpaths_are_refused_with_the_segment_named(spec, words):
    with pytest.raises(tp.ToolpathError, match=words.replace("(", r"\(")):
        tp.parse(spec)


def test_tracking_along_a_straight_and_a_circular_segment():
    """No cut (a_p = 0): the servo's tracking error at the tool (tool.deviation without
    the links' elastic part, toolpath.run_toolpath) is zero at rest. With
    the velocity feed-forward it is e ≈ A·a (README): the acceleration compliance A
    (2 × 2, xy) from the path's constant acceleration phases along +x (start) and −y
    (end) predicts the error on the arc (centripetal a = v²/R) and ≈ 0 at constant feed."""
    segs, acc = tp.parse(CORNER)
    res, m = tp.run_toolpath(segs, acc, depth=0.0, step=1e-4, dwell=0.02)
    dev = res.extra["servo_error"][:, :2]
    assert np.abs(dev[0]).max() == 0.0
    v, t_ramp = 5e-3, 0.1
    t0 = m.blocks[0][0]
    t_end = t0 + m.blocks[0][1]

    def mean_over(a, b):
        sel = (res.t >= a) & (res.t <= b)
        return dev[sel].mean(axis=0), np.abs(dev[sel]).max(axis=0)

    # the settled halves of the ramps: a = +0.05 along x, then -0.05 along y
    e_x, _ = mean_over(t0 + 0.05, t0 + 0.095)
    e_y, _ = mean_over(t_end - 0.095, t_end - 0.05)
    A = np.column_stack([e_x / acc, e_y / -acc])
    # constant feed on the first line (after the ramp has settled, before the arc)
    t_arc = t0 + t_ramp + (1e-3 - 0.5 * acc * t_ramp ** 2) / v
    _, line_max = mean_over(t0 + t_ramp + 0.04, t_arc)
    # the middle of the arc (away from the jumps of acceleration at its ends)
    t_arc_end = t_arc + (math.pi / 2 * 1e-3) / v
    sel = (res.t > t_arc + 0.3 * (t_arc_end - t_arc)) & (res.t < t_arc_end - 0.3 * (t_arc_end - t_arc))
    pred = []
    for t in res.t[sel]:
        p = m.state(t)[0]
        radial = (p[:2] - 1e-3) / 1e-3                  # from the centre (1, 1) mm
        pred.append(A @ (-v * v / 1e-3 * radial))
    pred = np.array(pred)
    err = np.abs(dev[sel] - pred).max()
    scale = np.abs(pred).max()
    print(f"acceleration compliance A = {A.tolist()} s²; |e| at constant feed on the line "
          f"{line_max.max():.3e} m; arc: predicted {scale:.3e} m, measured within "
          f"{err:.3e} m of the prediction ({err / scale:.2%})")
    assert abs(A[0, 0]) > 1e-7 and abs(A[1, 1]) > 1e-7       # the servo does lag
    assert line_max.max() < 0.05 * abs(A[0, 0]) * acc          # ≈ 0 at constant feed
    assert err < 0.15 * scale


def test_a_toolpath_cut_and_its_fmu_state_round_trip():
    spec = {"feed": 300, "acceleration": 0.1, "segments": [
        {"G": 1, "to": [0.1, 0, 0]},
        {"G": 3, "to": [0.2, 0.1, 0], "center": [0, 0.1]}]}
    segs, acc = tp.parse(spec)
    res, m = tp.run_toolpath(segs, acc, depth=0.1e-3, dwell=0.002, replay_from=2000)
    n = len(res.t)
    dev, force = res.extra["replay"]
    assert len(dev) == n - 2000
    assert np.array_equal(dev, res.deviation[2000:]), "replayed deviation bit for bit"
    assert np.array_equal(force, res.force[2000:]), "replayed force bit for bit"
    # it cut: a force along the path, turning with it (feed along x, then along y)
    assert np.abs(res.force).max() > 0.1
    s = tp.along_path(res, m)[0]
    assert s[-1] == pytest.approx(m.length, rel=1e-12)


def test_a_toolpath_that_leaves_the_workspace_is_an_error_naming_the_command():
    # Straight up by 150 mm: slider heights 0.164 + 0.15 m pass slider.d_max = 0.3 m.
    segs, acc = tp.parse({"feed": 60000, "acceleration": 50.0, "segments": [
        {"G": 1, "to": [0, 0, 150]}]})
    with pytest.raises(RuntimeError, match=r"tool\.r_cmd = .*slider\.d_max"):
        tp.run_toolpath(segs, acc, depth=0.0, step=1e-4, dwell=0.0)
