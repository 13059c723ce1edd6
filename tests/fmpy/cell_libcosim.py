"""The milling cell in libcosim (libcosimpy): MillingCell.ssp loaded with its own
parameter values, run with libcosim's fixed-step (Jacobi) algorithm.

libcosim (0.11, libcosimpy 0.0.6) facts this relies on, read from its source and
checked in test_cell.py:
- `CosimExecution.from_ssp_file(ssp)` takes the step from the SSD's OSP annotation
  (`osp:FixedStepAlgorithm baseStepSize`); `from_ssp_file(ssp, step_size=ns)` replaces
  it. Times are integer nanoseconds; the FMUs get t = ns / 1e9.
- The first parameter set of each component is applied: parameters before
  fmi2SetupExperiment, inputs (a_p, n, f_z here) in initialization mode. Enumeration
  variables are ignored (so PkmFlex's solver.method must be an Integer).
- fixed_step_algorithm: two initialization iterations (set inputs, get outputs,
  transfer), exit initialization, transfer; then per step every simulator does
  set inputs -> fmi2DoStep -> get outputs (the two in parallel threads), and the
  outputs are transferred to the connected inputs for the next step: Jacobi with
  zero-order hold. Input derivatives are never set.
- A depth profile is applied through an override manipulator: the value given before
  step k is set on MillingForce.a_p at the start of step k.

usage: python tests/fmpy/cell_libcosim.py [--ssp FILE] [--depth MM] [--speed RPM]
           [--stop S] [--step H] [--ramp S] [--csv FILE]
"""
import argparse
import ctypes
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from cell import DEVIATION, FORCE, SSP, CellResult, DepthProfile, time_grid  # noqa: E402


def version():
    """Version of the libcosim library inside libcosimpy, e.g. '0.11.2'."""
    from libcosimpy._internal import libcosimc

    class V(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    f = libcosimc().cosim_libcosim_version
    f.restype = V
    v = f()
    return f"{v.major}.{v.minor}.{v.patch}"


def quiet(level="ERROR"):
    """libcosim's console log level (it warns, for instance, about every Enumeration)."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel[level])


def _last_error():
    from libcosimpy._internal import get_last_error_message
    return get_last_error_message()


class Execution:
    """A libcosim execution of the SSP with the two cell components looked up by name."""

    def __init__(self, ssp=SSP, step=None):
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        ssp = pathlib.Path(ssp)
        if not ssp.exists():
            raise FileNotFoundError(f"{ssp} does not exist: run `pkm package-ssp` first")
        self.h_ns = None if step is None else int(round(step * 1e9))
        self.ex = (CosimExecution.from_ssp_file(str(ssp)) if step is None
                   else CosimExecution.from_ssp_file(str(ssp), step_size=self.h_ns))
        self.index = {}
        self.vars = {}
        for name in ("PkmFlex", "MillingForce"):
            i = self.ex.slave_index_from_instance_name(name)
            if i is None:
                raise KeyError(f"{ssp}: libcosim found no component '{name}'")
            self.index[name] = i
            self.vars[name] = {v.name.decode(): v for v in self.ex.slave_variables(i)}
        self.observer = CosimObserver.create_last_value()
        self.ex.add_observer(self.observer)
        self.manipulator = CosimManipulator.create_override()
        self.ex.add_manipulator(self.manipulator)
        # The per-step calls through prototypes made once (libcosimpy builds a ctypes
        # wrapper on every call), on preallocated arrays.
        from libcosimpy._internal import libcosimc
        lib = libcosimc()
        self._get_real = lib.cosim_observer_slave_get_real
        self._get_real.restype = ctypes.c_int
        self._get_real.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_uint32),
                                   ctypes.c_size_t, ctypes.POINTER(ctypes.c_double)]
        self._set_real = lib.cosim_manipulator_slave_set_real
        self._set_real.restype = ctypes.c_int
        self._set_real.argtypes = self._get_real.argtypes
        self._calls = {}

    def ref(self, component, name):
        try:
            return self.vars[component][name].reference
        except KeyError:
            raise KeyError(f"libcosim sees no variable '{name}' in {component} (Enumeration "
                           f"variables are ignored)") from None

    def initial_real(self, component, name, value):
        if not self.ex.real_initial_value(self.index[component], self.ref(component, name),
                                          float(value)):
            raise RuntimeError(f"libcosim refused {component}.{name} = {value}: {_last_error()}")

    def override_real(self, component, name, value):
        """Overrides the input `name` from the next step on (override manipulator)."""
        key = ("set", component, name)
        if key not in self._calls:
            self._calls[key] = (self.index[component],
                                (ctypes.c_uint32 * 1)(self.ref(component, name)),
                                (ctypes.c_double * 1)())
        idx, vr, buf = self._calls[key]
        buf[0] = float(value)
        if self._set_real(self.manipulator.ptr(), idx, vr, 1, buf) != 0:
            raise RuntimeError(f"libcosim refused to override {component}.{name}: {_last_error()}")

    def reals(self, component, names):
        """Last values of the Real variables `names` (last-value observer)."""
        key = ("get", component, tuple(names))
        if key not in self._calls:
            n = len(names)
            self._calls[key] = (self.index[component],
                                (ctypes.c_uint32 * n)(*[self.ref(component, x) for x in names]),
                                (ctypes.c_double * n)())
        idx, vr, buf = self._calls[key]
        if self._get_real(self.observer.ptr(), idx, vr, len(buf), buf) != 0:
            raise RuntimeError(f"libcosim observer: {_last_error()}")
        return buf[:]

    def step(self):
        if not self.ex.step():
            raise RuntimeError(f"libcosim step failed: {_last_error()}")

    def time(self):
        return self.ex.status().current_time * 1e-9


def run_ssp(ssp=SSP, depth=None, speed=None, stop=0.02, step=1e-5, feed=None):
    """Runs MillingCell.ssp in libcosim to `stop` with the fixed step `step`; returns a
    CellResult at t_1 .. t_N (libcosim's observers see the values after each step): the
    deviation after the step, and the force MillingForce produced in it (the F_tool
    transferred to PkmFlex for the next step).

    depth: None keeps the SSP's a_p; a number or a DepthProfile (any function of t) sets
    a_p(t_0) as the initial value and, if it varies, a_p(t_k) before each step through
    the override manipulator. speed, feed: initial values of n, f_z (None: the SSP's)."""
    quiet()
    cell = Execution(ssp, step)
    ts = time_grid(stop, step)
    profile = None
    if depth is not None:
        profile = depth if callable(depth) else DepthProfile(float(depth))
        cell.initial_real("MillingForce", "a_p", profile(ts[0]))
    if speed is not None:
        cell.initial_real("MillingForce", "n", speed)
    if feed is not None:
        cell.initial_real("MillingForce", "f_z", feed)
    varying = profile is not None and not (isinstance(profile, DepthProfile)
                                           and profile.is_constant())
    n = len(ts) - 1
    deviation = np.empty((n, 3))
    force = np.empty((n, 3))
    a_p = np.empty(n)
    a_p_seen = np.empty(n)
    start = time.perf_counter()
    for k in range(n):
        if varying:
            cell.override_real("MillingForce", "a_p", profile(ts[k]))
        cell.step()
        deviation[k] = cell.reals("PkmFlex", DEVIATION)
        force[k] = cell.reals("MillingForce", FORCE)
        a_p_seen[k] = cell.reals("MillingForce", ["a_p"])[0]
        a_p[k] = profile(ts[k + 1]) if profile is not None else a_p_seen[k]
    wall = time.perf_counter() - start
    t_end = cell.time()
    if abs(t_end - ts[-1]) > 1e-12:
        raise RuntimeError(f"libcosim ended at t = {t_end} s, expected {ts[-1]} s")
    # a_p_seen[k]: the a_p MillingForce held during step k (read back through the
    # observer), i.e. the value set at t_k.
    return CellResult(ts[1:], deviation, force, a_p, wall,
                      master=f"libcosim {version()} (fixed step, Jacobi)",
                      extra={"a_p_seen": a_p_seen})


def align(ours, lc):
    """`ours` (t_0 .. t_N) restricted to the times of the libcosim result `lc`."""
    idx = np.searchsorted(ours.t, lc.t)
    if np.any(np.abs(ours.t[idx] - lc.t) > 1e-12):
        raise ValueError("the two runs are not on the same time grid")
    return CellResult(ours.t[idx], ours.deviation[idx], ours.force[idx], ours.a_p[idx],
                      ours.wall, ours.master)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ssp", default=str(SSP))
    ap.add_argument("--depth", type=float, default=None, help="a_p (mm; default: the SSP's)")
    ap.add_argument("--speed", type=float, default=None, help="n (rpm; default: the SSP's)")
    ap.add_argument("--stop", type=float, default=0.02)
    ap.add_argument("--step", type=float, default=1e-5)
    ap.add_argument("--ramp", type=float, default=0.0)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    depth = None if args.depth is None else DepthProfile(args.depth * 1e-3, ramp=args.ramp)
    r = run_ssp(args.ssp, depth, args.speed, args.stop, args.step)
    print(f"{r.master}: {len(r.t)} steps to {args.stop:g} s in {r.wall:.2f} s wall "
          f"({args.stop / r.wall:.4f} simulated s per wall s)")
    print(f"last: deviation {r.deviation[-1]} m, F_tool {r.force[-1]} N")
    if args.csv:
        r.write_csv(args.csv)
        print(f"wrote {args.csv}")


if __name__ == "__main__":
    main()
