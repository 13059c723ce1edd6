"""The call-sequence fuzzer (fuzz_fmu.py) in CI: a few thousand seeded sequences per FMU
with zero findings and with the coverage that shows they got past initialization into
every kind of call; the fuzzer's checks made to fire (deliberately wrong invariants, a
hanging and a crashing call), so that a run with zero findings means something; a run
with no exclusions at all; the valgrind scenario over both FMUs'
C API when valgrind is installed."""
import os
import pathlib
import shutil

import pytest

from fuzz_fmu import Fuzzer

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU_DIR = pathlib.Path(os.environ.get("PKMFLEX_FMU_DIR", ROOT / "target" / "fmu"))
PKM = pathlib.Path(os.environ.get("PKMFLEX_PKM", ROOT / "target" / "release" / "pkm"))

# Classes of calls that hit open defects, left out of the zero-findings runs until they
# are fixed (each with a strict xfail run without it): none open today.
KNOWN = ()
# (FMU, sequences, calls per sequence, seed): ~1 min for both on the 2-core machine.
CI_RUNS = [("PkmFlex", 2000, 40, 10_000), ("MillingForce", 2000, 40, 20_000)]


def fmu(name):
    path = FMU_DIR / f"{name}.fmu"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: build it (.ci/build-fmu)")
    return path


@pytest.mark.parametrize("name,sequences,calls,seed", CI_RUNS, ids=[r[0] for r in CI_RUNS])
def test_seeded_sequences_find_nothing(name, sequences, calls, seed):
    rep = Fuzzer(fmu(name), calls, jobs=2, exclude=KNOWN).run(sequences, seed)
    print(rep.summary())
    assert rep.sequences == sequences
    assert not rep.findings, rep.summary()
    c = rep.coverage
    # A fuzzer that never gets past initialization tests nothing: most sequences step a
    # running model, and every kind of hostile call was made many times.
    assert c["sequences-reached-step"] >= 0.8 * sequences, rep.summary()
    assert c["steps-ok"] >= 3 * sequences, rep.summary()
    assert c["refused"] >= sequences, rep.summary()
    for key in ("states-set", "serialized", "corrupt-refused", "replays", "reentry", "stale"):
        assert c.get(key, 0) >= 0.02 * sequences, (key, rep.summary())
    if name == "PkmFlex":  # 10 MN-class loads drive the machine singular: discarded steps
        assert c.get("discard", 0) > 0, rep.summary()


@pytest.mark.parametrize("inject,kind", [
    ("time", "time-lost"),         # the fuzzer's time off by 1e-12 s per step
    ("nan", "nonfinite"),          # a NaN planted in what the fuzzer read
    ("refusal", "refusal-changed"),  # an input changed behind a refused call
    ("replay", "replay"),          # an input changed before the replay
])
def test_each_invariant_fires_when_violated(inject, kind):
    rep = Fuzzer(fmu("MillingForce"), 40, replay_fraction=1.0, inject=inject).run(20, 7)
    kinds = rep.kinds()
    assert kinds.get(kind, 0) > 0, rep.summary()
    assert all(f["seed"] in range(7, 27) for f in rep.findings)


def test_a_wrong_time_is_also_seen_in_the_state_header():
    rep = Fuzzer(fmu("MillingForce"), 60, inject="time").run(20, 3)
    assert rep.kinds().get("header", 0) > 0, rep.summary()


def test_a_hanging_call_is_killed_and_reported_with_its_seed():
    rep = Fuzzer(fmu("MillingForce"), 20, budget=0.3, hang_margin=1.0, inject="hang").run(2, 41)
    hangs = [f for f in rep.findings if f["kind"] == "hang"]
    assert sorted(f["seed"] for f in hangs) == [41, 42], rep.summary()
    assert all(f["call"] == 5 for f in hangs)


def test_a_crashing_call_is_reported_with_its_seed_and_the_run_goes_on():
    rep = Fuzzer(fmu("MillingForce"), 20, inject="crash").run(3, 50)
    crashes = [f for f in rep.findings if f["kind"] == "crash"]
    assert sorted(f["seed"] for f in crashes) == [50, 51, 52], rep.summary()
    assert all("exit code -11" in f["detail"] for f in crashes), rep.summary()


@pytest.mark.parametrize("name", ["PkmFlex"])
def test_without_exclusions_nothing_is_found(name):
    """Every class of call, huge finite values (1e300 inputs, parameters, derivatives,
    patched state bytes) and restore = replay with radau and motion commands included:
    the defects once kept out (huge-finite: issue 14; radau-replay, command-replay:
    issue 10's configuration cache) are fixed."""
    rep = Fuzzer(fmu(name), 40, jobs=2).run(400, 30_000)
    print(rep.summary())
    assert not rep.findings, rep.summary()


def test_milling_force_without_exclusions_finds_nothing():
    """MillingForce refuses values outside the min/max of its model description (a
    displacement of 1.8e308 m is no longer accepted to give NaN forces)."""
    rep = Fuzzer(fmu("MillingForce"), 40, jobs=2).run(400, 30_000)
    print(rep.summary())
    assert not rep.findings, rep.summary()


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_the_cell_over_both_c_apis_is_clean_under_memcheck():
    import valgrind_fmu
    if not PKM.exists():
        raise FileNotFoundError(f"{PKM} does not exist: cargo build --release")
    f = valgrind_fmu.run(PKM, stop=0.002, method="linearized", timeout=120)
    print(f["command"], f["errors"], f["definitely_lost"])
    assert f["errors"] == 0 and f["invalid_accesses"] == 0, f["log"][-4000:]
    assert f["definitely_lost"] == (0, 0), f["log"][-4000:]
    assert f["clean"]
