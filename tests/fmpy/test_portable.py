"""The packed linux64 binaries of both FMUs are the portable ones (.ci/build-fmu links
them with zig against the glibc 2.17 symbol set, manylinux2014): `objdump -T` of each
`binaries/linux64/*.so` references no GLIBC version above 2.17 and no library beyond
the C runtime, and the portable PkmFlex and MillingForce give, through fmpy, the same
outputs bit for bit as the same code linked on this machine (target/release)."""
import pathlib
import re
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest

from pkmfmu import FMU, PKM, ROOT, impulse_signal, tmpdir

FMU_DIR = FMU.parent
BASELINE = (2, 17)
# What a manylinux2014 binary may link: the C runtime (ld-linux, libc, libm, libpthread,
# libdl, librt) and libgcc_s; we need no more than that.
BASE_LIBRARIES = {"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
                  "ld-linux-x86-64.so.2", "libgcc_s.so.1"}
BINARIES = {"PkmFlex.fmu": "binaries/linux64/PkmFlex.so",
            "MillingForce.fmu": "binaries/linux64/MillingForce.so"}


def glibc_versions(objdump_t):
    """The GLIBC versions named in the output of `objdump -T`, as (major, minor) tuples,
    with the symbols that need each."""
    found = {}
    for line in objdump_t.splitlines():
        m = re.search(r"\(?GLIBC_(\d+)\.(\d+)(?:\.\d+)?\)?\s+(\S+)\s*$", line)
        if m:
            found.setdefault((int(m.group(1)), int(m.group(2))), []).append(m.group(3))
    return found


def packed(name):
    fmu = FMU_DIR / name
    if not fmu.exists():
        raise FileNotFoundError(f"{fmu} does not exist: run .ci/build-fmu")
    so = pathlib.Path(tmpdir()) / pathlib.Path(BINARIES[name]).name
    with zipfile.ZipFile(fmu) as z:
        so.write_bytes(z.read(BINARIES[name]))
    return so


def objdump(flag, so):
    return subprocess.run(["objdump", flag, str(so)], capture_output=True, text=True,
                          check=True).stdout


@pytest.mark.parametrize("name", sorted(BINARIES))
def test_the_packed_binary_needs_glibc_2_17_at_most(name):
    versions = glibc_versions(objdump("-T", packed(name)))
    assert versions, "objdump -T shows no GLIBC symbol versions at all"
    newest = max(versions)
    print(f"{name}: newest GLIBC version referenced {newest[0]}.{newest[1]}")
    too_new = {f"GLIBC_{v[0]}.{v[1]}": s for v, s in versions.items() if v > BASELINE}
    assert not too_new, f"{name} needs a glibc newer than 2.17: {too_new}"


@pytest.mark.parametrize("name", sorted(BINARIES))
def test_the_packed_binary_needs_only_the_c_runtime(name):
    needed = set(re.findall(r"NEEDED\s+(\S+)", objdump("-p", packed(name))))
    assert "libc.so.6" in needed
    assert needed <= BASE_LIBRARIES, needed - BASE_LIBRARIES


def test_the_version_check_sees_a_symbol_newer_than_the_baseline():
    """The check itself can fail: lines as objdump -T prints them for the binaries that
    cargo linked on Debian 12 (glibc 2.36) before the portable build."""
    text = """
0000000000000000      DF *UND*	0000000000000000 (GLIBC_2.35) hypot
0000000000000000  w   DF *UND*	0000000000000000 (GLIBC_2.34) pthread_once
0000000000000000      DF *UND*	0000000000000000 (GLIBC_2.2.5) memmove
0000000000000000      DF *UND*	0000000000000000  GLIBC_2.14  memcpy
"""
    versions = glibc_versions(text)
    assert versions == {(2, 35): ["hypot"], (2, 34): ["pthread_once"], (2, 2): ["memmove"],
                        (2, 14): ["memcpy"]}
    assert max(versions) > BASELINE


def host_fmus():
    """Both FMUs packed from the cdylibs that cargo linked for this machine."""
    libs = [ROOT / "target" / "release" / n for n in ("libpkm_flex.so", "libmilling_force.so")]
    if not all(p.exists() for p in libs):
        pytest.skip("target/release has no host-linked cdylibs (cargo build --release)")
    out = pathlib.Path(tmpdir())
    subprocess.run([str(PKM), "package-fmu", "--no-plot", "--lib", str(libs[0]),
                    "--out", str(out / "PkmFlex.fmu"), "--milling-lib", str(libs[1]),
                    "--milling-out", str(out / "MillingForce.fmu")],
                   check=True, capture_output=True)
    return out


def outputs(fmu, **kw):
    md = fmpy.read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    r = fmpy.simulate_fmu(str(fmu), output=names, **kw)
    return np.array([r[n] for n in names]), names


def test_portable_and_host_linked_binaries_compute_the_same_bits():
    host = host_fmus()
    for name in BINARIES:
        assert (host / name).read_bytes() != (FMU_DIR / name).read_bytes()
    # PkmFlex: the paper's impulse (radau), every output at every point to 0.03 s.
    stop = 0.03
    kw = dict(stop_time=stop, input=impulse_signal(stop=stop), output_interval=1e-5)
    portable, names = outputs(FMU_DIR / "PkmFlex.fmu", **kw)
    linked_here, _ = outputs(host / "PkmFlex.fmu", **kw)
    assert portable.shape == (len(names), 3001)
    assert np.isfinite(portable).all()
    diff = [n for n, a, b in zip(names, portable, linked_here) if a.tobytes() != b.tobytes()]
    assert not diff, f"outputs that differ between the two PkmFlex binaries: {diff}"
    # MillingForce: the default cut with a rigid tool at a_p = 0.1 mm, to 0.01 s.
    kw = dict(stop_time=0.01, output_interval=1e-5, start_values={"a_p": 1e-4})
    portable, names = outputs(FMU_DIR / "MillingForce.fmu", **kw)
    linked_here, _ = outputs(host / "MillingForce.fmu", **kw)
    assert np.abs(portable).max() > 0
    diff = [n for n, a, b in zip(names, portable, linked_here) if a.tobytes() != b.tobytes()]
    assert not diff, f"outputs that differ between the two MillingForce binaries: {diff}"
