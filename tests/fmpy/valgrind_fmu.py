"""A fixed scenario over the C API of both FMUs under valgrind's memcheck: `pkm bench-cell`
(Rust, loads PkmFlex.so and MillingForce.so with dlopen and runs the milling cell through
their C functions: instantiate, initialize, set/get, input derivatives, output
derivatives, steps, free; crates/pkm-tools/src/cell/importer.rs) with the linearized method for a short
cut. No Python under valgrind, so no suppression file is needed.

Clean means: no memcheck error (invalid read/write, use of uninitialised values, invalid
free) and 0 bytes definitely lost (`--errors-for-leak-kinds=definite`, so a definite
leak is an error and sets the exit code).

    python tests/fmpy/valgrind_fmu.py [--pkm target/release/pkm] [--lib ...] [--milling-lib ...]
                                      [--stop 0.002] [--method linearized]

Prints the figures (errors, definitely/indirectly/possibly lost, still reachable) and
exits 0 when clean, 1 otherwise, 2 when valgrind is not installed.
"""
import argparse
import pathlib
import re
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
ERROR_EXIT = 99


def run(pkm=None, lib=None, milling_lib=None, stop=0.002, method="linearized", timeout=600):
    """Runs the scenario under memcheck; returns a dict of the figures and the log."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise FileNotFoundError("valgrind is not installed (apt-get install valgrind)")
    pkm = pathlib.Path(pkm or ROOT / "target" / "release" / "pkm")
    cmd = [valgrind, "--tool=memcheck", f"--error-exitcode={ERROR_EXIT}", "--leak-check=full",
           "--errors-for-leak-kinds=definite", "--keep-debuginfo=yes", str(pkm), "bench-cell",
           "--stop", str(stop), "--method", method]
    if lib:
        cmd += ["--lib", str(lib)]
    if milling_lib:
        cmd += ["--milling-lib", str(milling_lib)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    log = p.stderr

    def lost(kind):
        m = re.search(rf"{kind}: ([\d,]+) bytes in ([\d,]+) blocks", log)
        return (int(m.group(1).replace(",", "")), int(m.group(2).replace(",", ""))) if m \
            else (0, 0)

    m = re.search(r"ERROR SUMMARY: ([\d,]+) errors", log)
    figures = {
        "command": " ".join(cmd),
        "exit_code": p.returncode,
        "errors": int(m.group(1).replace(",", "")) if m else None,
        "definitely_lost": lost("definitely lost"),
        "indirectly_lost": lost("indirectly lost"),
        "possibly_lost": lost("possibly lost"),
        "still_reachable": lost("still reachable"),
        "invalid_accesses": len(re.findall(r"Invalid (read|write|free)", log)),
        "uninitialised": len(re.findall(r"uninitialised", log)),
        "stdout": p.stdout,
        "log": log,
    }
    figures["clean"] = (p.returncode == 0 and figures["errors"] == 0
                        and figures["definitely_lost"][0] == 0)
    return figures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pkm")
    ap.add_argument("--lib")
    ap.add_argument("--milling-lib")
    ap.add_argument("--stop", type=float, default=0.002)
    ap.add_argument("--method", default="linearized")
    ap.add_argument("--log", action="store_true", help="print valgrind's log")
    a = ap.parse_args(argv)
    try:
        f = run(a.pkm, a.lib, a.milling_lib, a.stop, a.method)
    except FileNotFoundError as e:
        print(e)
        return 2
    if a.log or not f["clean"]:
        print(f["log"])
    print(f["command"])
    print(f"memcheck: {f['errors']} errors, {f['invalid_accesses']} invalid reads/writes/frees, "
          f"{f['uninitialised']} uses of uninitialised values; definitely lost "
          f"{f['definitely_lost'][0]} bytes in {f['definitely_lost'][1]} blocks, indirectly "
          f"{f['indirectly_lost'][0]}, possibly {f['possibly_lost'][0]}, still reachable "
          f"{f['still_reachable'][0]} bytes in {f['still_reachable'][1]} blocks: "
          f"{'clean' if f['clean'] else 'NOT CLEAN'}")
    return 0 if f["clean"] else 1


if __name__ == "__main__":
    sys.exit(main())
