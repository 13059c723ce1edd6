"""Distributed sweeps (dask_sweep.py) on a LocalCluster with 2 worker processes: the
results of the Dask sweep are those of a sequential run of the same points in this
process (chatter.run_point; bit for bit: the CSV holds repr of every float), a resumed
sweep runs only what is missing from results.csv, a failing task (an unreachable pose)
is reported in failures.csv while the others finish, and the command connects to a
running scheduler given by address."""
import csv
import math

import pytest

import chatter
import dask_sweep
from cell import require_fmus

POSE = (30.0, 140.0, 280.0, 0.164, 0.163, 0.163)
# d1 = 10 m: the forward kinematics of PkmFlex cannot assemble it (fmi2GetReal error).
UNREACHABLE = (30.0, 140.0, 280.0, 10.0, 0.163, 0.163)
# Short runs: 12 tooth periods (72 ms at 5000 rpm) after the settle are the least the
# classifier fits.
RUN_KW = dict(duration=0.15)
RPM = [5000.0, 7000.0]
DEPTHS = [0.05e-3, 0.15e-3]                 # a_lim ≈ 0.085 and 0.083 mm at this pose


@pytest.fixture(scope="module")
def client():
    require_fmus()
    c = dask_sweep.local_client(2)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


def rows_of(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def same(a, b):
    return a == b or (math.isnan(a) and math.isnan(b))


def test_sweep_equals_sequential_resumes_and_reports_failures(client, tmp_path):
    assert len(client.scheduler_info()["workers"]) == 2
    tasks = dask_sweep.grid([POSE], RPM, DEPTHS)
    bad = dask_sweep.grid([UNREACHABLE], RPM[:1], DEPTHS[:1])
    rep = dask_sweep.run_sweep(tasks + bad, tmp_path, client, run_kw=RUN_KW, progress=False)
    keys = [t["key"] for t in tasks]
    assert sorted(rep["ran"]) == sorted(keys) and rep["skipped"] == []
    # The failure: reported with the FMU's message, the other four finished.
    assert [f["key"] for f in rep["failed"]] == [bad[0]["key"]]
    fails = dask_sweep.read_failures(tmp_path / "failures.csv")
    assert [f["key"] for f in fails] == [bad[0]["key"]]
    assert "cannot be assembled" in fails[0]["error"], fails[0]["error"]
    got = dask_sweep.read_results(tmp_path / "results.csv")
    assert sorted(got) == sorted(keys)
    # Both worker processes ran cells.
    assert len({r["pid"] for r in got.values()}) == 2

    # The same points, one after the other in this process.
    setup = chatter.Setup(edges=False, pose=POSE)
    for t in tasks:
        r = chatter.run_point(t["speed"], t["depth"], setup, **RUN_KW)
        c, d = r.result, got[t["key"]]
        assert d["cell"] == ("chatter" if c.chatter else "stable"), t["key"]
        assert (d["rpm"], d["depth_mm"], d["m"]) == (r.speed, r.depth * 1e3, r.m)
        assert (d["abs_mu"], d["mu_re"], d["mu_im"]) == (c.abs_mu, c.mu.real, c.mu.imag), \
            (t["key"], d, c)
        assert same(d["chatter_hz"], c.chatter_hz if c.chatter else float("nan"))
        assert d["growth_per_s"] == c.growth_per_s
    # The grid straddles the lobes (a_lim ≈ 0.085 mm at 5000 rpm, 0.083 at 7000 rpm).
    assert sorted(got[t["key"]]["cell"] for t in tasks) == ["chatter", "chatter",
                                                            "stable", "stable"]

    # Resumed with nothing deleted: no finished task runs again (the failed one is
    # retried and fails again); results.csv keeps one row per task.
    rep = dask_sweep.run_sweep(tasks + bad, tmp_path, client, run_kw=RUN_KW, progress=False)
    assert rep["ran"] == [] and sorted(rep["skipped"]) == sorted(keys)
    assert [f["key"] for f in rep["failed"]] == [bad[0]["key"]]
    assert len(rows_of(tmp_path / "results.csv")) == 4

    # One row deleted (and a half-written last line): only that task runs again, to the
    # same numbers.
    lines = (tmp_path / "results.csv").read_text().splitlines(keepends=True)
    gone = next(r for r in rows_of(tmp_path / "results.csv"))["key"]
    kept = [ln for ln in lines if not ln.startswith('"' + gone)]
    assert len(kept) == len(lines) - 1
    (tmp_path / "results.csv").write_text("".join(kept) + '"partial,row')
    rep = dask_sweep.run_sweep(tasks, tmp_path, client, run_kw=RUN_KW, progress=False)
    assert rep["ran"] == [gone] and rep["failed"] == []
    again = dask_sweep.read_results(tmp_path / "results.csv")
    assert sorted(again) == sorted(keys)
    for k in keys:
        a, b = dict(again[k]), dict(got[k])
        for d in (a, b):
            d.pop("wall_s"), d.pop("pid")
        assert all(same(a[f], b[f]) if isinstance(a[f], float) else a[f] == b[f]
                   for f in a), (k, a, b)
    assert len(rows_of(tmp_path / "results.csv")) == 4


def test_command_on_a_scheduler_given_by_address(client, tmp_path):
    """`dask_sweep.py --scheduler ADDRESS`: the tasks go to that scheduler's workers;
    its row equals the sequential run."""
    addr = client.scheduler.address
    assert addr.startswith("tcp://127.0.0.1:")
    pose = ",".join(f"{x:g}" for x in POSE)
    code = dask_sweep.main(["--poses", pose, "--rpm", "7000", "--depths", "0.15",
                            "--duration", "0.15", "--out", str(tmp_path), "--scheduler",
                            addr, "--no-plots"])
    assert code == 0
    (row,) = dask_sweep.read_results(tmp_path / "results.csv").values()
    r = chatter.run_point(chatter.snap_speed(7000.0)[0], 0.15 * 1e-3,
                          chatter.Setup(edges=False, pose=POSE), **RUN_KW)
    assert row["abs_mu"] == r.result.abs_mu and row["cell"] == "chatter"
    assert not (tmp_path / "failures.csv").read_text().strip().count("\n")
