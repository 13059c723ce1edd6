"""A toolpath of straight (G1) and circular (G2/G3) segments at a feed rate, run by the
milling cell (cell.py's fmpy master: PkmFlex + MillingForce) with the machine moving
along it and the cutter cutting along it; writes the tool vibration along the path.

Toolpath file (JSON; lengths in mm, feed rates in mm/min, as in G-code with G17, G21,
G90, G94):

    {"feed": 300,                  feed rate F (mm/min) of every segment unless it gives "F"
     "acceleration": 0.05,         path acceleration for starts and stops (m/s^2; default 0.05)
     "start": [0, 0, 0],           start, offset from the initial tool position (default 0)
     "segments": [
       {"G": 1, "to": [2, 0, 0]},                         straight line to (x, y, z)
       {"G": 3, "to": [4, 2, 0], "center": [0, 2]},       arc counter-clockwise (seen from +z)
       {"G": 2, "to": [6, 0, 0], "center": [2, 0], "F": 150}  arc clockwise
     ]}

"to" is the segment's end point (offset from the initial tool position in frame {O});
an arc's "center" is the offset (I, J) of its centre from the segment's start point (it
lies in the xy plane: the arc keeps z, and its end point must be at the same radius to
1e-6 mm). Points are commanded as PkmFlex tool.r_cmd[1..3] (inverse kinematics inside
the FMU), their derivatives as the input derivatives (the velocity feed-forward).

Velocity along the path: a block of segments that join with a continuous tangent (within
0.5 deg) and the same feed is run with a trapezoidal speed profile from rest to rest
(acceleration `acceleration`, the feed in between; a triangle if the block is too short);
at a corner the tool stops. The cut follows the motion: MillingForce's feed per tooth is
f_z = v 60 / (N n) (v the path speed, N teeth, n rpm), its feed_direction the direction of
the path tangent, the axial depth a_p constant (the tool is in the slot from the start; at
rest f_z = 0 and nothing is cut).

Tool vibration: PkmFlex tool.deviation (the tooltip minus the commanded tooltip: servo
tracking error + static deflection + the vibration of the cut); per spindle revolution
its mean (the quasi-static part) and half its peak-to-peak in x and y (the amplitude).

usage: python tests/fmpy/toolpath.py PATH.json --depth MM [--speed RPM] [--step H]
           [--dwell S] [--out DIR]
writes DIR/toolpath.csv (every communication point), DIR/vibration.csv (per
revolution) and DIR/toolpath.png."""
import argparse
import json
import math
import pathlib
import sys
from dataclasses import dataclass

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import cell  # noqa: E402
from pkmfmu import ROOT  # noqa: E402

DEFAULT_ACCELERATION = 0.05
# The cell's machine (cell.MACHINE_PARAMETERS) with radau: along a toolpath the linearized
# method re-linearises at almost every step (README, The machine that moves).
MACHINE_PARAMETERS = {**cell.MACHINE_PARAMETERS, "solver.method": 1}
CORNER_DEG = 0.5
MM = 1e-3


class ToolpathError(ValueError):
    """A toolpath that cannot be run; the message names the segment and the value."""


@dataclass
class Segment:
    """One G1/G2/G3 segment in m: start point, end point, centre (arcs), feed (m/s)."""
    kind: int
    start: np.ndarray
    end: np.ndarray
    feed: float
    center: np.ndarray | None = None

    def __post_init__(self):
        if self.kind == 1:
            self.length = float(np.linalg.norm(self.end - self.start))
            return
        c = self.center
        r0 = self.start[:2] - c[:2]
        r1 = self.end[:2] - c[:2]
        self.radius = float(np.hypot(*r0))
        self.a0 = math.atan2(r0[1], r0[0])
        sweep = math.atan2(r1[1], r1[0]) - self.a0
        ccw = self.kind == 3
        # G3: the sweep in (0, 2 pi]; G2: in [-2 pi, 0) (a full circle when end = start)
        if ccw:
            sweep = sweep % (2 * math.pi) or 2 * math.pi
        else:
            sweep = -((-sweep) % (2 * math.pi) or 2 * math.pi)
        self.sweep = sweep
        self.length = abs(sweep) * self.radius

    def point(self, s):
        """Position and unit tangent at arc length s from the start."""
        if self.kind == 1:
            u = (self.end - self.start) / self.length
            return self.start + s * u, u
        a = self.a0 + math.copysign(s / self.radius, self.sweep)
        c, si = math.cos(a), math.sin(a)
        p = np.array([self.center[0] + self.radius * c, self.center[1] + self.radius * si,
                      self.start[2]])
        sign = 1.0 if self.sweep > 0 else -1.0
        return p, np.array([-si * sign, c * sign, 0.0])


def _vector(x, what, n=3):
    try:
        v = np.array([float(c) for c in x], dtype=float)
    except (TypeError, ValueError):
        raise ToolpathError(f"{what} = {x!r}: not a list of {n} numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ToolpathError(f"{what} = {x!r}: not {n} finite numbers")
    return v


def parse(spec):
    """Segments (m, m/s) and the acceleration (m/s^2) of a toolpath dict (the JSON)."""
    if not isinstance(spec, dict):
        raise ToolpathError("a toolpath is a JSON object with 'segments'")
    acc = float(spec.get("acceleration", DEFAULT_ACCELERATION))
    if not (math.isfinite(acc) and acc > 0):
        raise ToolpathError(f"acceleration = {acc}: must be > 0 (m/s^2)")
    default_feed = spec.get("feed")
    here = _vector(spec.get("start", [0, 0, 0]), "start") * MM
    raw = spec.get("segments")
    if not isinstance(raw, list) or not raw:
        raise ToolpathError("segments: the toolpath has no segment")
    segments = []
    for k, g in enumerate(raw, 1):
        name = f"segment {k}"
        if not isinstance(g, dict) or g.get("G") not in (1, 2, 3):
            raise ToolpathError(f"{name}: G = {g.get('G') if isinstance(g, dict) else g!r}"
                                f" is not 1 (line), 2 (arc cw) or 3 (arc ccw)")
        feed = g.get("F", default_feed)
        if feed is None or not (isinstance(feed, (int, float)) and math.isfinite(feed)
                                and feed > 0):
            raise ToolpathError(f"{name}: feed F = {feed!r} must be > 0 (mm/min)")
        end = _vector(g.get("to"), f"{name}: to") * MM
        if np.linalg.norm(end - here) == 0 and g["G"] == 1:
            raise ToolpathError(f"{name}: a line of length 0 (to = start)")
        center = None
        if g["G"] in (2, 3):
            center = here[:2] + _vector(g.get("center"), f"{name}: center", 2) * MM
            if end[2] != here[2]:
                raise ToolpathError(f"{name}: an arc keeps z (from {here[2] / MM} mm to "
                                    f"{end[2] / MM} mm): helical arcs are not supported")
            r0 = np.hypot(*(here[:2] - center))
            r1 = np.hypot(*(end[:2] - center))
            if r0 == 0 or abs(r1 - r0) > 1e-9:
                raise ToolpathError(f"{name}: the end is {r1 / MM:.6g} mm from the centre, "
                                    f"the start {r0 / MM:.6g} mm: not an arc")
            center = np.array([center[0], center[1], here[2]])
        segments.append(Segment(g["G"], here.copy(), end, feed * MM / 60.0, center))
        here = end
    return segments, acc


def load(path):
    with open(path) as f:
        try:
            spec = json.load(f)
        except json.JSONDecodeError as e:
            raise ToolpathError(f"{path}: not JSON ({e})") from None
    return parse(spec)


class Motion:
    """The commanded motion along the segments: blocks of tangent-continuous segments of
    one feed, each a trapezoidal speed profile from rest to rest, after `dwell` s at the
    start and followed by `dwell` s at the end. at(t) gives the tool offset (m), its rate
    (m/s), MillingForce's f_z (m) and feed_direction (rad) for `teeth` and `speed`."""

    def __init__(self, segments, acceleration, teeth, speed, dwell=0.01):
        self.segments, self.acc = segments, acceleration
        self.teeth, self.speed, self.dwell = teeth, speed, dwell
        blocks, current = [], [0]
        for k in range(1, len(segments)):
            _, t_end = segments[k - 1].point(segments[k - 1].length)
            _, t_start = segments[k].point(0.0)
            angle = math.degrees(math.acos(min(1.0, max(-1.0, float(np.dot(t_end, t_start))))))
            if angle <= CORNER_DEG and segments[k].feed == segments[k - 1].feed:
                current.append(k)
            else:
                blocks.append(current)
                current = [k]
        blocks.append(current)
        # (t_start, duration, length, feed, t_ramp, segment indices, cumulative starts)
        self.blocks = []
        t = dwell
        s_path = 0.0
        for b in blocks:
            length = sum(segments[k].length for k in b)
            v = segments[b[0]].feed
            t_ramp = v / acceleration
            if acceleration * t_ramp ** 2 > length:   # triangle: never at full feed
                t_ramp = math.sqrt(length / acceleration)
                v = acceleration * t_ramp
                duration = 2 * t_ramp
            else:
                duration = 2 * t_ramp + (length - acceleration * t_ramp ** 2) / v
            starts = np.cumsum([0.0] + [segments[k].length for k in b])
            self.blocks.append((t, duration, length, v, t_ramp, b, starts, s_path))
            t += duration
            s_path += length
        self.stop = t + dwell
        self.length = s_path

    def _profile(self, block, t):
        """Distance and speed along the block at time t (clamped to the block)."""
        t0, duration, length, v, t_ramp, *_ = block
        a = self.acc
        x = min(max(t - t0, 0.0), duration)
        if x < t_ramp:
            return 0.5 * a * x * x, a * x
        if x > duration - t_ramp:
            y = duration - x
            return length - 0.5 * a * y * y, a * y
        return 0.5 * a * t_ramp ** 2 + v * (x - t_ramp), v

    def state(self, t):
        """(position, velocity, unit tangent, path position s) at t."""
        block = self.blocks[-1]
        for b in self.blocks:
            if t < b[0] + b[1]:
                block = b
                break
        s, v = self._profile(block, t)
        _, _, length, _, _, idx, starts, s0 = block
        j = min(int(np.searchsorted(starts, s, side="right")) - 1, len(idx) - 1)
        seg = self.segments[idx[j]]
        p, u = seg.point(min(s - starts[j], seg.length))
        return p, v * u, u, s0 + s

    def at(self, t):
        p, v, u, _ = self.state(t)
        f_z = float(np.hypot(v[0], v[1])) * 60.0 / (self.teeth * self.speed)
        return list(p), list(v), f_z, math.atan2(u[1], u[0])


TOOL_DR = [f"tool.dr[{i}]" for i in (1, 2, 3)]


def run_toolpath(segments, acceleration, depth, speed=None, step=1e-5, dwell=0.01,
                 replay_from=None, machine_parameters=None, fmu_dir=None):
    """Runs the cell along the toolpath; returns (CellResult, Motion). depth: a_p (m).
    The result's extra["servo_error"] is the servo's tracking error at the tool,
    tool.deviation − (tool.dr − tool.dr(0)) = rigid tooltip(q_a) − rigid tooltip(q_ref):
    the deviation without the links' elastic part (which changes with the pose: the
    static deflection under gravity differs from that at t = 0, and the cut)."""
    d = pathlib.Path(fmu_dir or cell.FMU_DIR)
    machine, process = d / "PkmFlex.fmu", d / "MillingForce.fmu"
    cell.require_fmus(d)
    n = speed if speed is not None else cell.fmu_start(process, "n")
    teeth = int(cell.fmu_start(process, "teeth"))
    motion = Motion(segments, acceleration, teeth, n, dwell)
    stop = round(motion.stop / step) * step
    res = cell.run_cell(depth, speed=n, stop=stop, step=step, machine_fmu=machine,
                        process_fmu=process, motion=motion, replay_from=replay_from,
                        machine_parameters=machine_parameters or MACHINE_PARAMETERS,
                        record=TOOL_DR)
    dr = res.extra["record"]
    res.extra["servo_error"] = res.deviation - (dr - dr[0])
    return res, motion


def along_path(res, motion):
    """Per communication point: path position s (m), commanded offset (m), feed speed
    (m/s), f_z (m), feed direction (rad)."""
    rows = []
    for t in res.t:
        p, v, u, s = motion.state(t)
        rows.append([s, *p, float(np.hypot(v[0], v[1])), math.atan2(u[1], u[0])])
    a = np.array(rows)
    f_z = a[:, 4] * 60.0 / (motion.teeth * motion.speed)
    return a[:, 0], a[:, 1:4], a[:, 4], f_z, a[:, 5]


def per_revolution(res, motion, s):
    """Windows of one spindle revolution: (mid time, mid s, mean deviation (x, y), half
    the peak-to-peak (x, y)) of tool.deviation."""
    n_rev = max(1, int(round(60.0 / motion.speed / (res.t[1] - res.t[0]))))
    out = []
    for k in range(0, len(res.t) - n_rev + 1, n_rev):
        w = slice(k, k + n_rev)
        d = res.deviation[w, :2]
        out.append([res.t[k + n_rev // 2], s[k + n_rev // 2], *d.mean(axis=0),
                    *(0.5 * np.ptp(d, axis=0))])
    return np.array(out)


def write(res, motion, out):
    """DIR/toolpath.csv, DIR/vibration.csv; returns (path data, per revolution)."""
    s, r, v, f_z, psi = along_path(res, motion)
    cols = np.column_stack([res.t, s, r, v, f_z, psi, res.deviation, res.force, res.a_p])
    header = ",".join(["time", "s", "r_cmd[1]", "r_cmd[2]", "r_cmd[3]", "feed_speed", "f_z",
                       "feed_direction"] + cell.DEVIATION + cell.FORCE + ["a_p"])
    np.savetxt(out / "toolpath.csv", cols, delimiter=",", header=header, comments="",
               fmt="%.17g")
    rev = per_revolution(res, motion, s)
    np.savetxt(out / "vibration.csv", rev, delimiter=",", comments="", fmt="%.17g",
               header="time,s,mean_deviation_x,mean_deviation_y,amplitude_x,amplitude_y")
    return (s, r, v), rev


def plot(res, motion, path_data, rev, path):
    """The path in xy coloured by the vibration amplitude, the amplitude and the mean
    deviation against the path position, and the feed speed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s, r, v = path_data
    fig, ax = plt.subplots(1, 2, figsize=(14, 6), constrained_layout=True)
    amp = np.hypot(rev[:, 4], rev[:, 5]) * 1e6
    pts = np.array([motion.state(t)[0] for t in rev[:, 0]])
    ax[0].plot(r[:, 0] / MM, r[:, 1] / MM, color="0.8", lw=4, zorder=1)
    from matplotlib.colors import LogNorm
    floor = max(float(np.min(amp)), 1e-3 * float(np.max(amp)), 1e-6)
    sc = ax[0].scatter(pts[:, 0] / MM, pts[:, 1] / MM, c=np.maximum(amp, floor), s=10,
                       cmap="viridis", norm=LogNorm(vmin=floor, vmax=max(amp.max(), floor)),
                       zorder=2)
    fig.colorbar(sc, ax=ax[0], label="vibration amplitude |(A_x, A_y)| per revolution [µm]")
    ax[0].set(xlabel="x offset [mm]", ylabel="y offset [mm]", aspect="equal",
              title=f"toolpath ({motion.length / MM:.2f} mm), a_p = "
                    f"{np.max(res.a_p) / MM:.3g} mm, n = {motion.speed:.0f} rpm")
    ax[0].grid(alpha=0.3)
    sm = rev[:, 1] / MM
    ax[1].plot(sm, rev[:, 4] * 1e6, label="amplitude x (½ peak-to-peak per revolution)")
    ax[1].plot(sm, rev[:, 5] * 1e6, label="amplitude y")
    ax[1].plot(sm, rev[:, 2] * 1e6, ls="--", label="mean deviation x (tracking + static)")
    ax[1].plot(sm, rev[:, 3] * 1e6, ls="--", label="mean deviation y")
    ax[1].set(xlabel="path position s [mm]", ylabel="tool.deviation [µm]",
              title="tool vibration along the path")
    ax[1].grid(alpha=0.3)
    ax[1].legend(loc="upper right", fontsize=8)
    tw = ax[1].twinx()
    tw.plot(s / MM, v * 60 / MM, color="0.6", lw=0.8)
    tw.set_ylabel("feed speed [mm/min] (grey)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("toolpath", help="toolpath JSON file")
    ap.add_argument("--depth", type=float, default=0.1, help="axial depth of cut a_p (mm)")
    ap.add_argument("--speed", type=float, default=None, help="spindle speed n (rpm; "
                    "default: MillingForce's start value)")
    ap.add_argument("--step", type=float, default=1e-5, help="communication step h (s)")
    ap.add_argument("--dwell", type=float, default=0.01, help="time at rest before and "
                    "after the path (s)")
    ap.add_argument("--fmu-dir", default=str(cell.FMU_DIR))
    ap.add_argument("--out", default=str(ROOT / "out" / "toolpath"))
    args = ap.parse_args(argv)
    try:
        segments, acc = load(args.toolpath)
    except (OSError, ToolpathError) as e:
        sys.exit(f"toolpath.py: {e}")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res, motion = run_toolpath(segments, acc, args.depth * MM, speed=args.speed,
                               step=args.step, dwell=args.dwell, fmu_dir=args.fmu_dir)
    print(f"{len(segments)} segments, {motion.length / MM:.3f} mm in {motion.stop:.3f} s: "
          f"{len(res.t) - 1} steps in {res.wall:.1f} s wall "
          f"({motion.stop / res.wall:.3f} simulated s per wall s)")
    path_data, rev = write(res, motion, out)
    moving = rev[:, 1] > 0
    print(f"vibration amplitude per revolution: max x {rev[:, 4].max() * 1e6:.3f} µm, "
          f"y {rev[:, 5].max() * 1e6:.3f} µm; mean deviation within "
          f"[{rev[moving, 2].min() * 1e6:.3f}, {rev[moving, 2].max() * 1e6:.3f}] µm in x, "
          f"[{rev[moving, 3].min() * 1e6:.3f}, {rev[moving, 3].max() * 1e6:.3f}] µm in y")
    plot(res, motion, path_data, rev, out / "toolpath.png")
    for f in ("toolpath.csv", "vibration.csv", "toolpath.png"):
        print(f"wrote {out / f}")


if __name__ == "__main__":
    main()
