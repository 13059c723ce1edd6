"""Distributed chatter sweeps on Dask: the milling cell (chatter.run_point, PkmFlex.fmu +
MillingForce.fmu through our fmpy master) at every (pose, spindle speed, depth) of a
grid, one Dask task per cell run, classified by the Poincaré multiplier of chatter.py.

The tasks run on a `distributed.LocalCluster` (N worker processes, one thread each, the
scheduler and workers on 127.0.0.1, no dashboard) or on any running Dask scheduler
(`--scheduler tcp://host:port`; its workers must have this directory, fmpy and the FMUs
at the paths given by --fmu-dir). Each task is independent; the client writes a row to
DIR/results.csv as each task finishes (flushed), so an interrupted sweep resumes: a task
whose key (pose|rpm|depth) is already in results.csv is not submitted again. A task
that raises (or whose worker dies) is written to DIR/failures.csv with the exception
text, the others go on; failures.csv holds the failures of the last invocation (failed
tasks are retried on the next one). Then, per pose, DIR/chatter_map_<i>.png: the grid
over `pkm lobes --machine --pose ...` of that pose (chatter.plot_sweep), and the count
of runs classified as the lobes predict.

usage:
  python tests/fmpy/dask_sweep.py --poses "30,140,280,0.164,0.163,0.163;35,135,285,0.164,0.163,0.163" \
      --rpm 5000:9000:5 --depths 0.05,0.1,0.15 --out DIR [--scheduler tcp://host:port] \
      [--workers N] [--edges] [--duration S] [--fmu-dir D] [--pkm P] [--no-plots]
(--depths in mm, a list or FROM:TO:COUNT; --poses θ1,θ2,θ3 (deg), d1,d2,d3 (m), ';'
between poses, "q_a0" for the FMU's default pose.)
"""
import argparse
import csv
import os
import pathlib
import sys
import time
import traceback

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import chatter  # noqa: E402
from cell import FMU_DIR, MACHINE_PARAMETERS  # noqa: E402
from pkmfmu import PKM  # noqa: E402

# One row of results.csv per finished task; floats written with repr (round-trip exact).
RESULT_FIELDS = ["key", "pose", "rpm", "depth_mm", "cell", "abs_mu", "mu_re", "mu_im",
                 "growth_per_s", "chatter_hz", "saturated", "m", "h_us", "wall_s", "pid"]
FAILURE_FIELDS = ["key", "pose", "rpm", "depth_mm", "error"]
DEFAULT_POSE = "q_a0"


def pose_label(pose):
    """The canonical text of a pose (the key's first part): repr of each float."""
    return DEFAULT_POSE if pose is None else ",".join(repr(float(x)) for x in pose)


def task_key(pose, speed, depth):
    """Key of a task: pose | snapped speed (rpm) | depth (m), all repr."""
    return f"{pose_label(pose)}|{float(speed)!r}|{float(depth)!r}"


def grid(poses, rpm, depths, h_max=1e-5):
    """The tasks (dicts: key, pose, speed, depth) of poses × speeds × depths; the speeds
    snapped to a whole number of steps per tooth period (chatter.snap_speed), depths m."""
    tasks = []
    for p in poses:
        for n in rpm:
            s = chatter.snap_speed(float(n), h_max=h_max)[0]
            for a in depths:
                tasks.append(dict(key=task_key(p, s, a), pose=p, speed=s, depth=float(a)))
    return tasks


def run_task(task, fmu_dir, src_dir, zeta, edges, run_kw):
    """One cell run in a worker process: chatter.run_point at the task's pose, speed and
    depth; returns the row of results.csv. `src_dir` (this directory) is put on the
    worker's sys.path and `fmu_dir` is passed explicitly, so a worker needs neither the
    client's working directory nor its environment."""
    if src_dir not in sys.path:
        sys.path.insert(0, src_dir)
    import chatter as ch
    setup = ch.Setup(zeta=zeta, edges=edges,
                     pose=None if task["pose"] is None else tuple(task["pose"]))
    r = ch.run_point(task["speed"], task["depth"], setup, fmu_dir=fmu_dir, **run_kw)
    c = r.result
    return dict(key=task["key"], pose=pose_label(task["pose"]), rpm=r.speed,
                depth_mm=r.depth * 1e3, cell="chatter" if c.chatter else "stable",
                abs_mu=c.abs_mu, mu_re=c.mu.real, mu_im=c.mu.imag,
                growth_per_s=c.growth_per_s,
                chatter_hz=c.chatter_hz if c.chatter else float("nan"),
                saturated=c.saturated, m=r.m, h_us=r.h * 1e6, wall_s=r.wall, pid=os.getpid())


def _cell(v):
    return repr(v) if isinstance(v, float) else v


def read_results(path):
    """Rows of a results.csv (dicts with typed values), last row per key. A partial last
    line (an interrupted write) is cut off the file, so that task runs again."""
    path = pathlib.Path(path)
    if not path.exists():
        return {}
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as f:
            f.truncate(cut)
    rows = {}
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        if rd.fieldnames is not None and rd.fieldnames != RESULT_FIELDS:
            raise ValueError(f"{path}: columns {rd.fieldnames} are not {RESULT_FIELDS}")
        for r in rd:
            if None in r or any(v is None for v in r.values()):
                continue
            rows[r["key"]] = _typed(r)
    return rows


def _typed(r):
    out = dict(r)
    for k in ("rpm", "depth_mm", "abs_mu", "mu_re", "mu_im", "growth_per_s", "chatter_hz",
              "h_us", "wall_s"):
        out[k] = float(r[k])
    out["m"] = int(r["m"])
    out["pid"] = int(r["pid"])
    out["saturated"] = r["saturated"] == "True"
    return out


def read_failures(path):
    path = pathlib.Path(path)
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class _Table:
    """A CSV file that rows are appended to and flushed one by one."""

    def __init__(self, path, fields, fresh=False):
        new = fresh or not path.exists() or path.stat().st_size == 0
        self.f = open(path, "w" if new else "a", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=fields)
        if new:
            self.w.writeheader()
            self.f.flush()

    def add(self, row):
        self.w.writerow({k: _cell(v) for k, v in row.items()})
        self.f.flush()

    def close(self):
        self.f.close()


def local_client(n_workers=2):
    """A Client on a new LocalCluster: n worker processes with one thread each, all on
    127.0.0.1, no dashboard (nothing listens beyond the loopback)."""
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster)


def _ship_by_value():
    """Tasks of this module go to the workers by value (as from __main__), so a worker
    needs only chatter.py and cell.py (found through src_dir), not this module."""
    if __name__ != "__main__":
        import cloudpickle
        cloudpickle.register_pickle_by_value(sys.modules[__name__])


def run_sweep(tasks, out_dir, client, fmu_dir=None, zeta=MACHINE_PARAMETERS["damping.zeta"],
              edges=False, run_kw=None, progress=True):
    """Submits the tasks not yet in out_dir/results.csv to `client`, one future each,
    appends each result as it arrives, writes the failures to out_dir/failures.csv.
    Returns dict(rows (all of the grid that have a result, grid order), ran (keys run
    now), skipped (keys found), failed (rows of failures.csv), wall_s)."""
    from distributed import as_completed
    _ship_by_value()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    done = read_results(out / "results.csv")
    todo = [t for t in tasks if t["key"] not in done]
    skipped = [t["key"] for t in tasks if t["key"] in done]
    fmu_dir = str(pathlib.Path(fmu_dir or FMU_DIR).resolve())
    results = _Table(out / "results.csv", RESULT_FIELDS)
    failures = _Table(out / "failures.csv", FAILURE_FIELDS, fresh=True)
    failed, ran = [], []
    tty = progress and sys.stderr.isatty()
    t0 = time.perf_counter()
    futs = {client.submit(run_task, t, fmu_dir, str(HERE), zeta, edges, run_kw or {},
                          key=f"cell-{t['key']}", pure=False): t for t in todo}
    try:
        for i, fut in enumerate(as_completed(futs), 1):
            t = futs[fut]
            try:
                row = fut.result()
                results.add(row)
                done[t["key"]] = row
                ran.append(t["key"])
            except Exception as e:  # the task raised, or its worker died
                text = "".join(traceback.format_exception_only(type(e), e)).strip()
                f = dict(key=t["key"], pose=pose_label(t["pose"]), rpm=t["speed"],
                         depth_mm=t["depth"] * 1e3, error=text)
                failures.add(f)
                failed.append(f)
            fut.release()
            if progress:
                el = time.perf_counter() - t0
                line = (f"[{'#' * (30 * i // len(todo)):<30}] {i}/{len(todo)} tasks "
                        f"({len(skipped)} done before), {len(failed)} failed, {el:.0f} s, "
                        f"{i / el * 60:.1f} runs/min")
                if tty:
                    sys.stderr.write("\r" + line + "   ")
                    sys.stderr.flush()
                elif i == len(todo):
                    sys.stderr.write(line + "\n")
    finally:
        results.close()
        failures.close()
        if tty and todo:
            sys.stderr.write("\n")
    wall = time.perf_counter() - t0
    rows = [done[t["key"]] for t in tasks if t["key"] in done]
    return dict(rows=rows, ran=ran, skipped=skipped, failed=failed, wall_s=wall)


def lobes_task(speeds, pose, zeta, edges, steps, pkm, src_dir):
    """`pkm lobes --machine` of a pose at `speeds` (chatter.lobes), in a worker."""
    if src_dir not in sys.path:
        sys.path.insert(0, src_dir)
    import chatter as ch
    setup = ch.Setup(zeta=zeta, edges=edges, pose=None if pose is None else tuple(pose))
    return ch.lobes(list(speeds), setup, steps=steps, pkm=pkm)


def chatter_maps(rows, poses, rpm_range, out_dir, zeta, edges, pkm=PKM, steps=160,
                 points=201, client=None):
    """Per pose: the lobes of that pose at the grid speeds (a_lim, lobes' verdict per
    row) and over `points` speeds for DIR/chatter_map_<i>.png; the `pkm lobes` calls
    run as tasks on `client` when given (in this process otherwise). Returns the rows
    with a_lim_mm, lobes and agrees added, and the PNG paths."""
    out = pathlib.Path(out_dir)
    lo, hi = rpm_range
    fine = [float(x) for x in np.linspace(lo, hi, points)] if hi > lo else [lo]
    pkm = str(pathlib.Path(pkm).resolve())
    jobs = []
    for i, p in enumerate(poses):
        pr = [dict(r) for r in rows if r["pose"] == pose_label(p)]
        if pr:
            speeds = sorted({r["rpm"] for r in pr})
            jobs.append((i, p, pr, speeds))
    args = [(sp, p, zeta, edges, steps, pkm, str(HERE)) for _, p, _, speeds in jobs
            for sp in (speeds, fine)]
    if client is not None:
        _ship_by_value()
        futs = [client.submit(lobes_task, *a, pure=False) for a in args]
        res = client.gather(futs)
    else:
        res = [lobes_task(*a) for a in args]
    marked, paths = [], []
    for j, (i, p, pr, speeds) in enumerate(jobs):
        at, lob = res[2 * j], res[2 * j + 1]
        a_at = dict(zip(speeds, at["a_lim"]))
        for r in pr:
            a = a_at[r["rpm"]]
            r["a_lim_mm"] = a * 1e3 if a is not None else float("nan")
            r["lobes"] = "chatter" if a is not None and r["depth_mm"] > a * 1e3 else "stable"
            r["agrees"] = r["lobes"] == r["cell"]
        marked += pr
        path = out / f"chatter_map_{i}.png"
        pose_text = "q_a0" if p is None else (
            "θ = (" + ", ".join(f"{x:g}" for x in p[:3]) + ")°, d = ("
            + ", ".join(f"{x:g}" for x in p[3:]) + ") m")
        chatter.plot_sweep(pr, lob, path,
                           f"cell vs pkm lobes --machine, {pose_text}: "
                           f"{len(pr)} runs, edges {'kept' if edges else '0'}")
        paths.append(path)
    return marked, paths


def parse_poses(text):
    poses = []
    for s in text.split(";"):
        s = s.strip()
        if not s:
            continue
        if s == DEFAULT_POSE:
            poses.append(None)
            continue
        v = tuple(float(x) for x in s.split(","))
        if len(v) != 6:
            raise argparse.ArgumentTypeError(f"a pose has 6 numbers, not {len(v)}: {s!r}")
        poses.append(v)
    return poses


def parse_range(text):
    """FROM:TO:COUNT or a comma-separated list."""
    if ":" in text:
        a, b, c = text.split(":")
        return [float(x) for x in np.linspace(float(a), float(b), int(c))]
    return [float(x) for x in text.split(",") if x.strip()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", default=DEFAULT_POSE, help="';' between poses (deg, m)")
    ap.add_argument("--rpm", default="5000:9000:5", help="FROM:TO:COUNT or a list")
    ap.add_argument("--depths", default="0.05,0.1,0.15", help="mm: a list or FROM:TO:COUNT")
    ap.add_argument("--out", required=True)
    ap.add_argument("--scheduler", help="address of a running Dask scheduler "
                    "(default: a LocalCluster)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="LocalCluster worker processes")
    ap.add_argument("--edges", action="store_true", help="keep MillingForce's edge "
                    "coefficients (default 0, the system of the lobes)")
    ap.add_argument("--zeta", type=float, default=MACHINE_PARAMETERS["damping.zeta"])
    ap.add_argument("--duration", type=float, default=0.3, help="s after the ramp")
    ap.add_argument("--ramp", type=float, help="s (run_point's default 0.04)")
    ap.add_argument("--settle", type=float, help="s (run_point's default 0.06)")
    ap.add_argument("--fmu-dir", default=str(FMU_DIR))
    ap.add_argument("--pkm", default=str(PKM))
    ap.add_argument("--steps", type=int, default=160, help="pkm lobes --steps")
    ap.add_argument("--map-points", type=int, default=201,
                    help="speeds of the lobes drawn in each chatter map")
    ap.add_argument("--no-plots", action="store_true", help="no lobes, no chatter maps")
    args = ap.parse_args(argv)
    poses = parse_poses(args.poses)
    rpm = parse_range(args.rpm)
    depths = [a * 1e-3 for a in parse_range(args.depths)]
    tasks = grid(poses, rpm, depths)
    run_kw = {k: v for k, v in (("duration", args.duration), ("ramp", args.ramp),
                                ("settle", args.settle)) if v is not None}
    from distributed import Client
    client = Client(args.scheduler) if args.scheduler else local_client(args.workers)
    try:
        return _sweep_and_report(args, client, poses, rpm, depths, tasks, run_kw)
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and not args.scheduler:
            cluster.close()


def _sweep_and_report(args, client, poses, rpm, depths, tasks, run_kw):
    n_workers = len(client.scheduler_info().get("workers", {}))
    rep = run_sweep(tasks, args.out, client, fmu_dir=args.fmu_dir, zeta=args.zeta,
                    edges=args.edges, run_kw=run_kw)
    out = pathlib.Path(args.out)
    ran = len(rep["ran"])
    print(f"{len(tasks)} tasks ({len(poses)} poses x {len(rpm)} speeds x {len(depths)} "
          f"depths): {ran} run now in {rep['wall_s']:.1f} s on {n_workers} workers"
          + (f" ({ran / rep['wall_s'] * 60:.1f} runs/min)" if ran else "")
          + f", {len(rep['skipped'])} already in results.csv, {len(rep['failed'])} failed")
    for f in rep["failed"]:
        print(f"  failed: {f['key']}: {f['error'].splitlines()[-1][:200]}")
    rows = rep["rows"]
    n_ch = sum(r["cell"] == "chatter" for r in rows)
    print(f"{len(rows)} results: {n_ch} chatter, {len(rows) - n_ch} stable; "
          f"wrote {out / 'results.csv'}")
    if rep["failed"]:
        print(f"wrote {out / 'failures.csv'}")
    if not args.no_plots and rows:
        t0 = time.perf_counter()
        speeds = [t["speed"] for t in tasks]
        marked, paths = chatter_maps(rows, poses, (min(speeds), max(speeds)), out,
                                     args.zeta, args.edges, pkm=args.pkm, steps=args.steps,
                                     points=args.map_points, client=client)
        for p in poses:
            pr = [r for r in marked if r["pose"] == pose_label(p)]
            if pr:
                ok = sum(r["agrees"] for r in pr)
                print(f"pose {pose_label(p)}: {ok}/{len(pr)} as the lobes predict")
                for r in pr:
                    if not r["agrees"]:
                        print(f"  differs: {r['rpm']:.2f} rpm, {r['depth_mm']:.4f} mm "
                              f"(a_lim {r['a_lim_mm']:.4f} mm): cell {r['cell']}, "
                              f"|mu| {r['abs_mu']:.5f}")
        print(f"lobes and maps in {time.perf_counter() - t0:.1f} s")
        for p in paths:
            print(f"wrote {p}")
    return 1 if rep["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
