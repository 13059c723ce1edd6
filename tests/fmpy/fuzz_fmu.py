"""A random call-sequence fuzzer of the FMI 2.0 Co-Simulation C API of PkmFlex.fmu and
MillingForce.fmu (issue "Hostile callers", item 6), through ctypes on the extracted .so.

Each sequence is drawn from a seed (`random.Random(seed)`); sequence i of a run with
`--seed S` has the seed S + i, so `--seed S+i --sequences 1 --trace` replays it call by
call. A sequence instantiates the FMU (right and wrong GUIDs, types, NULL arguments),
sets parameters (mostly valid, some extreme), initializes, steps (right and wrong
communication points; tiny, odd, negative, NaN step sizes), sets and reads variables of
every type on valid, unknown and wrong-type value references with normal, huge, NaN and
infinite values, sets input derivatives of orders 0..3, reads output derivatives, gets,
sets, frees, serializes and deserializes FMU states (also flipped, truncated, extended
and NaN-patched bytes), resets, terminates, frees, and calls a freed or NULL handle.

Invariants checked after every call (a violation is a *finding*):

- the status is in 0..5 (`status-range`);
- a call the FMI 2.0 state machine forbids in the current state is refused with
  fmi2Error (`illegal-accepted`);
- a *refusal* changes nothing (`refusal-changed`): a refusal is any fmi2Error except
  `fmi2ExitInitializationMode` (whose fmi2Error is a model failure: invalid parameters,
  the instance enters the error state) — wrong state, unknown value reference, wrong
  type, a value that cannot be taken, a bad step argument, a state that cannot be
  restored or bytes that cannot be read. Compared before/after: every readable Real
  (outputs, inputs, parameters), fmi2LastSuccessfulTime, and (for every call that is
  not a getter) the serialized FMU state byte for byte;
- a `fmi2DoStep` with valid arguments that returns fmi2Error (a model that fails
  without a discard) puts the instance into the error state, which the serialized
  state's header must show;
- a *model failure* of `fmi2DoStep` is fmi2Discard: the instance is then in the state
  "step failed", fmi2LastSuccessfulTime is unchanged and the outputs are those at the
  start of the step (relative 1e-9: re-evaluation may differ in round-off)
  (`discard-moved`);
- after fmi2OK (or fmi2Warning) no readable Real is NaN or infinite (`nonfinite`), nor
  any value a getter returned;
- time is never lost (`time-lost`): fmi2GetRealStatus(fmi2LastSuccessfulTime) equals the
  sum of the accepted steps from the start (tracked by the fuzzer; the FMU takes t_c + h
  from the caller), and the header of every serialized state (its instance state and
  time) agrees with the fuzzer's model of the instance (`header`);
- restore = replay (`replay`), on a sample of sequences: a state saved at t1 in "step
  complete", K calls recorded; fmi2SetFMUstate of the state and the same K calls give
  bit-identical statuses, values and outputs; the same for the state serialized and
  deserialized (whose serialization must equal the original bytes, `roundtrip`) and for
  those bytes deserialized into a fresh instance;
- a call from inside the logger callback is refused (`reentry-accepted`); a stale or
  NULL handle is refused (`stale-accepted`); a panic caught at the C boundary is logged
  as "internal error (panic)" (`panic`); the logger is called with the format "%s"
  (`logger-format`); the memory callbacks are never used (`memory-callbacks`);
- no call takes longer than its budget (`slow-call`, measured in the worker); a call
  that does not return within budget + 5 s is a `hang` (the worker process is killed by
  the watchdog of the parent) and a worker that dies is a `crash`; both are reported
  with the sequence seed and the call, and the run goes on with a new worker.

Library: `Fuzzer(fmu_path, ...).run(sequences, seed)` returns a `Report` (sequences,
calls, findings, coverage counts). Command: see `main()` / `--help`.
"""
import argparse
import ctypes
import math
import multiprocessing
import os
import random
import shutil
import struct
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from ctypes import (CFUNCTYPE, POINTER, Structure, byref, c_char, c_char_p, c_double, c_int,
                    c_size_t, c_uint, c_void_p)

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
MODEL_EXCHANGE, CO_SIMULATION = 0, 1
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = 0, 1, 2, 3

# The FMI 2.0 Co-Simulation instance states (the codes of the serialized header).
INSTANTIATED, INIT, STEP_COMPLETE, STEP_FAILED, TERMINATED_MODE, ERROR_MODE = range(6)
MODE_NAMES = ["instantiated", "initialization", "stepComplete", "stepFailed", "terminated",
              "error"]
ANY = frozenset(range(6))
# Where each function may be called: FMI 2.0 standard, Sec. 4.2.4 (state machine of the
# co-simulation slave). Independent of the FMU's own tables.
ALLOWED = {
    "fmi2SetDebugLogging": ANY,
    "fmi2SetupExperiment": {INSTANTIATED},
    "fmi2EnterInitializationMode": {INSTANTIATED},
    "fmi2ExitInitializationMode": {INIT},
    "fmi2Terminate": {STEP_COMPLETE, STEP_FAILED},
    "fmi2Reset": ANY,
    "get": {INIT, STEP_COMPLETE, STEP_FAILED, TERMINATED_MODE, ERROR_MODE},
    "set": {INSTANTIATED, INIT, STEP_COMPLETE},
    "fmi2SetRealInputDerivatives": {INSTANTIATED, INIT, STEP_COMPLETE},
    "fmi2GetRealOutputDerivatives": {STEP_COMPLETE, STEP_FAILED, TERMINATED_MODE, ERROR_MODE},
    "fmi2DoStep": {STEP_COMPLETE},
    "fmi2CancelStep": set(),  # never allowed here: no asynchronous step is pending
    "status": {STEP_COMPLETE, STEP_FAILED, TERMINATED_MODE},
    "state": ANY,
}
GETTERS = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
           "fmi2GetRealOutputDerivatives", "fmi2GetStatus", "fmi2GetRealStatus",
           "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
           "fmi2GetFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
           "fmi2GetDirectionalDerivative"}

LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
STEP_FINISHED = CFUNCTYPE(None, c_void_p, c_int)


class CallbackFunctions(Structure):
    """fmi2CallbackFunctions. The logger is declared with the one string argument of the
    "%s" format the FMUs use (checked: `logger-format`)."""
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", c_void_p)]


P_VR, P_REAL, P_INT, P_STR = POINTER(c_uint), POINTER(c_double), POINTER(c_int), POINTER(c_char_p)
P_STATE, P_BYTE = POINTER(c_void_p), POINTER(c_char)
C = c_void_p  # fmi2Component
SIGNATURES = {  # name: (restype, argtypes), FMI 2.0 fmi2Functions.h / fmi2FunctionTypes.h
    "fmi2GetTypesPlatform": (c_char_p, []),
    "fmi2GetVersion": (c_char_p, []),
    "fmi2SetDebugLogging": (c_int, [C, c_int, c_size_t, P_STR]),
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p,
                                   POINTER(CallbackFunctions), c_int, c_int]),
    "fmi2FreeInstance": (None, [C]),
    "fmi2SetupExperiment": (c_int, [C, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [C]),
    "fmi2ExitInitializationMode": (c_int, [C]),
    "fmi2Terminate": (c_int, [C]),
    "fmi2Reset": (c_int, [C]),
    "fmi2GetReal": (c_int, [C, P_VR, c_size_t, P_REAL]),
    "fmi2GetInteger": (c_int, [C, P_VR, c_size_t, P_INT]),
    "fmi2GetBoolean": (c_int, [C, P_VR, c_size_t, P_INT]),
    "fmi2GetString": (c_int, [C, P_VR, c_size_t, P_STR]),
    "fmi2SetReal": (c_int, [C, P_VR, c_size_t, P_REAL]),
    "fmi2SetInteger": (c_int, [C, P_VR, c_size_t, P_INT]),
    "fmi2SetBoolean": (c_int, [C, P_VR, c_size_t, P_INT]),
    "fmi2SetString": (c_int, [C, P_VR, c_size_t, P_STR]),
    "fmi2GetFMUstate": (c_int, [C, P_STATE]),
    "fmi2SetFMUstate": (c_int, [C, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [C, P_STATE]),
    "fmi2SerializedFMUstateSize": (c_int, [C, c_void_p, POINTER(c_size_t)]),
    "fmi2SerializeFMUstate": (c_int, [C, c_void_p, P_BYTE, c_size_t]),
    "fmi2DeSerializeFMUstate": (c_int, [C, P_BYTE, c_size_t, P_STATE]),
    "fmi2GetDirectionalDerivative": (c_int, [C, P_VR, c_size_t, P_VR, c_size_t, P_REAL,
                                             P_REAL]),
    "fmi2SetRealInputDerivatives": (c_int, [C, P_VR, c_size_t, P_INT, P_REAL]),
    "fmi2GetRealOutputDerivatives": (c_int, [C, P_VR, c_size_t, P_INT, P_REAL]),
    "fmi2DoStep": (c_int, [C, c_double, c_double, c_int]),
    "fmi2CancelStep": (c_int, [C]),
    "fmi2GetStatus": (c_int, [C, c_int, P_INT]),
    "fmi2GetRealStatus": (c_int, [C, c_int, P_REAL]),
    "fmi2GetIntegerStatus": (c_int, [C, c_int, P_INT]),
    "fmi2GetBooleanStatus": (c_int, [C, c_int, P_INT]),
    "fmi2GetStringStatus": (c_int, [C, c_int, P_STR]),
}

NAN, INF = float("nan"), float("inf")
EXTREME_REALS = [NAN, INF, -INF, 1e300, -1e300, 1e30, -1e30, 5e-324, -0.0, 0.0,
                 1.7976931348623157e308, -1.0, -1e-300]
EXTREME_INTS = [0, -1, 7, 17, 2**31 - 1, -2**31, 1000, 1001, 6]


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


class Variable:
    def __init__(self, sv):
        self.name = sv.get("name")
        self.vr = int(sv.get("valueReference"))
        self.causality = sv.get("causality", "local")
        self.variability = sv.get("variability", "continuous")
        t = [c for c in sv if c.tag in ("Real", "Integer", "Boolean", "String",
                                        "Enumeration")][0]
        self.type = "Integer" if t.tag == "Enumeration" else t.tag
        self.start = t.get("start")
        self.min = t.get("min")
        self.max = t.get("max")


class FmuLib:
    """The FMU's binary, loaded with ctypes (exact signatures), and its description."""

    def __init__(self, fmu_path, unzipdir=None):
        self.path = str(fmu_path)
        self.own_dir = unzipdir is None
        self.dir = unzipdir or tempfile.mkdtemp(prefix="fmu-fuzz-")
        with zipfile.ZipFile(self.path) as z:
            z.extractall(self.dir)
        root = ET.parse(os.path.join(self.dir, "modelDescription.xml")).getroot()
        self.guid = root.get("guid")
        cs = root.find("CoSimulation")
        self.identifier = cs.get("modelIdentifier")
        self.max_output_derivative_order = int(cs.get("maxOutputDerivativeOrder", "0"))
        self.variables = [Variable(sv) for sv in root.find("ModelVariables")]
        self.by_name = {v.name: v for v in self.variables}
        self.categories = [c.get("name") for c in root.find("LogCategories") or []]
        so = os.path.join(self.dir, "binaries", "linux64", self.identifier + ".so")
        self.dll = ctypes.CDLL(so)
        self.f = {}
        for name, (restype, argtypes) in SIGNATURES.items():
            fn = getattr(self.dll, name)
            fn.restype, fn.argtypes = restype, argtypes
            self.f[name] = fn
        self.max_vr = max(v.vr for v in self.variables)

    def close(self):
        if self.own_dir:
            shutil.rmtree(self.dir, ignore_errors=True)


def header(b):
    """(mode, last successful time, start, stop or None) of serialized state bytes, or
    None if they do not parse (format of crates/fmi-export instance.rs)."""
    try:
        n = struct.unpack_from("<I", b, 12)[0]
        p = 16 + n
        mode = b[p]
        t, start = struct.unpack_from("<dd", b, p + 1)
        has_stop = b[p + 17]
        stop = struct.unpack_from("<d", b, p + 18)[0]
        return mode, t, start, (stop if has_stop else None)
    except (struct.error, IndexError):
        return None


# ------------------------------------------------------------------- model profiles

class Profile:
    """What 'valid' and 'extreme' values are for one FMU (the rest is generic)."""
    step_range = (1e-5, 1e-3)

    def __init__(self, lib):
        self.lib = lib

    def good_parameters(self, rng):
        return []

    def input_value(self, rng, v):
        return rng.uniform(-1.0, 1.0)


class PkmFlexProfile(Profile):
    def good_parameters(self, rng):
        out = [("solver.method", 2 if rng.random() < 0.85 else 1)]
        if rng.random() < 0.3:
            out.append(("modes", rng.choice([1, 1, 2, 2, 3])))
        perturbable = ["link.D_outer", "link.L", "link.E", "link.rho", "mass.carriage",
                       "mass.slider", "mass.column", "mass.platform", "platform.thickness",
                       "tool.L", "q0.d[1]", "q0.d[2]", "q0.d[3]", "q0.theta[1]",
                       "servo.Kp_theta", "servo.Kd_d", "solver.max_step"]
        for name in rng.sample(perturbable, rng.randint(0, 3)):
            v = self.lib.by_name.get(name)
            if v is not None:
                out.append((name, float(v.start) * (1 + rng.uniform(-0.02, 0.02))))
        if rng.random() < 0.15:
            out.append(("damping.zeta", rng.choice([0.0, 0.01, 0.05])))
        if rng.random() < 0.1:
            out.append(("servo.enabled", rng.choice([True, False])))
        if rng.random() < 0.1:
            out.append(("init.static_equilibrium", rng.choice([True, False])))
        if rng.random() < 0.1:
            out.append(("shape.out_of_plane", rng.randint(1, 5)))
        if rng.random() < 0.05:
            out.append(("shape.out_of_plane_set", "fixed-mass:1,fixed-pinned:1"))
        if rng.random() < 0.05:
            out.append(("shape.tip_inertia", rng.randint(1, 3)))
        return out

    def input_value(self, rng, v):
        if v.name.startswith(("F_theta", "F_d", "F_tool")):
            return rng.choice([0.0, rng.uniform(-20, 20), rng.uniform(-200, 200)])
        return rng.choice([0.0, rng.uniform(-1e-4, 1e-4)])  # commanded motion (m, rad)


class MillingForceProfile(Profile):
    def good_parameters(self, rng):
        out = []
        if rng.random() < 0.4:
            out.append(("teeth", rng.randint(1, 6)))
        if rng.random() < 0.2:
            out.append(("immersion", rng.choice([0.1, 0.25, 0.5, 1.0])))
        if rng.random() < 0.2:
            out.append(("up_milling", rng.random() < 0.5))
        if rng.random() < 0.2:
            out.append(("slices", rng.choice([0, 1, 5, 20, 100])))
        if rng.random() < 0.15:
            out.append(("runout.offset", rng.uniform(0, 5e-6)))
        if rng.random() < 0.1:
            out.append(("helix", rng.uniform(0, 0.8)))
        if rng.random() < 0.1:
            out.append(("pitch", rng.choice(["", "180,180", "170,190", "90,90,90,90"])))
        return out

    def input_value(self, rng, v):
        if v.name.startswith("dr"):
            return rng.choice([0.0, rng.uniform(-2e-5, 2e-5)])
        if v.name == "a_p":
            return rng.choice([0.0, rng.uniform(0, 2e-3)])
        if v.name == "n":
            return rng.choice([30000.0, rng.uniform(0, 60000)])
        if v.name == "f_z":
            return rng.choice([5e-6, rng.uniform(0, 1e-4)])
        return 0.0


def profile_for(lib):
    if lib.identifier == "PkmFlex":
        return PkmFlexProfile(lib)
    if lib.identifier == "MillingForce":
        return MillingForceProfile(lib)
    return Profile(lib)


# ------------------------------------------------------------------- one sequence

class Finding(Exception):
    pass


class Inst:
    """The fuzzer's model of one instance."""

    def __init__(self, handle, env):
        self.h = handle
        self.env = env
        self.mode = INSTANTIATED
        self.time = 0.0
        self.start = 0.0
        self.stop = None
        self.states = []  # [token, shadow (mode, time, start, stop), bytes or None]
        self.blobs = []   # serialized bytes seen
        self.messages = []
        self.reenter = False
        self.alive = True


class Sequence:
    """One seeded call sequence against one loaded library."""

    def __init__(self, lib, seed, calls, budget=5.0, replay_fraction=0.25, trace=None,
                 watch=None, inject=None, snap_fraction=0.3, exclude=()):
        self.lib, self.f = lib, lib.f
        self.seed = seed
        self.rng = random.Random(seed)
        self.max_calls = calls
        self.budget = budget
        self.replay_fraction = replay_fraction
        self.snap_fraction = snap_fraction
        self.trace = trace
        self.watch = watch
        self.inject = inject
        self.exclude = frozenset(exclude)
        # "radau-replay": no restore = replay check on a PkmFlex instance
        # with solver.method = radau; "command-replay": the motion commands of PkmFlex
        # (tool.r_cmd, q_cmd) are left alone (their first value re-linearises the machine,
        # and that linearisation is not free of round-off from the forward-kinematics warm
        # start, so a restored run differs in the last bits). For runs that must pass while
        # those known defects are open.
        self.extremes = list(EXTREME_REALS)
        self.profile = profile_for(lib)
        self.ncalls = 0
        self.findings = []
        self.insts = []
        self.dead = []  # freed handles
        self.cov = {}
        v = lib.variables
        self.reals = [x for x in v if x.type == "Real"]
        self.real_outputs = [x for x in self.reals if x.causality in ("output",
                                                                      "calculatedParameter")]
        self.real_inputs = [x for x in self.reals if x.causality == "input"]
        commands = ("tool.r_cmd", "q_cmd")
        if "command-replay" in self.exclude:  # the motion commands are not fuzzed
            self.real_inputs = [x for x in self.real_inputs if not x.name.startswith(commands)]
        self.obs_all = [x.vr for x in self.reals]
        self.obs_init = [x.vr for x in self.reals if x.causality in ("input", "parameter")]
        self.params = [x for x in v if x.causality == "parameter"]
        self.by_type = {t: [x for x in v if x.type == t]
                        for t in ("Real", "Integer", "Boolean", "String")}
        if "command-replay" in self.exclude:  # nor set as any other Real
            self.by_type["Real"] = [x for x in self.by_type["Real"]
                                    if not x.name.startswith(commands)]
        self.envs = {}
        self.recording = None
        self._make_callbacks()

    # ---------------------------------------------------------------- callbacks
    def _make_callbacks(self):
        def logger(env, name, status, category, fmt, arg):
            inst = self.envs.get(env or 0)
            if fmt != b"%s":
                self.finding("logger-format", "logger", f"format {fmt!r}")
                return
            text = (arg or b"").decode("utf-8", "replace")
            if "internal error (panic)" in text:
                self.finding("panic", "logger", text)
            if self.trace and status >= WARNING:
                self.trace(f"      log {STATUS_NAMES[status] if 0 <= status < 6 else status}: "
                           f"{text[:240]}")
            if inst is not None:
                if len(inst.messages) < 200:
                    inst.messages.append((status, text))
                if inst.reenter and inst.alive:
                    inst.reenter = False  # once: the refusal is logged too
                    vr = (c_uint * 1)(0)
                    out = (c_double * 1)()
                    s = self.f["fmi2GetReal"](inst.h, vr, 1, out)
                    self.count("reentry")
                    if s != ERROR:
                        self.finding("reentry-accepted", "logger",
                                     f"fmi2GetReal from inside the logger returned {s}")

        def allocate(n, size):
            self.finding("memory-callbacks", "allocateMemory", f"({n}, {size})")
            return None

        def free(p):
            if p:
                self.finding("memory-callbacks", "freeMemory", "called")

        self._logger, self._alloc, self._free = LOGGER(logger), ALLOCATE(allocate), FREE(free)
        self._step_finished = STEP_FINISHED(lambda env, s: None)

    def callbacks(self, env, null_logger=False):
        cb = CallbackFunctions()
        cb.logger = LOGGER() if null_logger else self._logger
        cb.allocateMemory, cb.freeMemory = self._alloc, self._free
        cb.stepFinished = self._step_finished
        cb.componentEnvironment = env
        return cb

    # ---------------------------------------------------------------- bookkeeping
    def count(self, key, n=1):
        self.cov[key] = self.cov.get(key, 0) + n

    def finding(self, kind, call, detail):
        root = call.split("#", 1)[-1].lstrip("0123456789 ").removeprefix("before ")
        f = {"kind": kind, "seed": self.seed, "call": self.ncalls,
             "function": root.split("(")[0].split(" ")[0], "where": call, "detail": detail}
        self.findings.append(f)
        if self.trace:
            self.trace(f"    FINDING {kind}: {call}: {detail}")

    def raw(self, name, *args, desc=None):
        """One C call, timed (budget) and announced to the watchdog."""
        self.ncalls += 1
        if self.watch is not None:
            self.watch.begin(self.ncalls, desc or name)
        if self.inject == "hang" and self.ncalls == 5:
            time.sleep(self.budget + 30)
        if self.inject == "crash" and self.ncalls == 5:
            ctypes.string_at(0)  # a segmentation fault
        t0 = time.perf_counter()
        r = self.f[name](*args)
        dt = time.perf_counter() - t0
        if self.watch is not None:
            self.watch.end()
        if dt > self.budget:
            self.finding("slow-call", name, f"{desc or name} took {dt:.2f} s "
                                            f"(budget {self.budget} s)")
        if self.trace:
            shown = r if not isinstance(r, int) or name in ("fmi2Instantiate",) else \
                STATUS_NAMES[r] if 0 <= r < 6 else r
            self.trace(f"  [{self.ncalls}] {desc or name} -> {shown}  ({dt * 1e3:.2f} ms)")
        if isinstance(r, int) and SIGNATURES[name][0] is c_int and not 0 <= r <= 5:
            self.finding("status-range", name, f"{desc or name} returned {r}")
        self.count("call:" + name)
        return r

    # ---------------------------------------------------------------- observation
    def observe(self, inst):
        """Every readable Real (bit patterns) and fmi2LastSuccessfulTime, reading only
        what the current state allows (in initialization mode only inputs and
        parameters: outputs would build the model)."""
        if not inst.alive:
            return None
        obs = {}
        if inst.mode in ALLOWED["get"]:
            vrs = self.obs_init if inst.mode == INIT else self.obs_all
            n = len(vrs)
            out = (c_double * n)()
            s = self.f["fmi2GetReal"](inst.h, (c_uint * n)(*vrs), n, out)
            obs["real"] = (s, tuple(out) if s in (OK, WARNING) else None)
        if inst.mode in ALLOWED["status"]:
            t = c_double()
            s = self.f["fmi2GetRealStatus"](inst.h, LAST_SUCCESSFUL_TIME, byref(t))
            obs["time"] = (s, t.value if s == OK else None)
        if self.inject == "nan" and "real" in obs and obs["real"][1]:
            obs["real"] = (obs["real"][0], (NAN,) + obs["real"][1][1:])
        return obs

    def snapshot(self, inst):
        """The serialized FMU state of the instance now (bytes), or None."""
        st = c_void_p()
        if self.f["fmi2GetFMUstate"](inst.h, byref(st)) != OK:
            return None
        size = c_size_t()
        data = None
        if self.f["fmi2SerializedFMUstateSize"](inst.h, st, byref(size)) == OK:
            buf = ctypes.create_string_buffer(size.value)
            if self.f["fmi2SerializeFMUstate"](inst.h, st, buf, size.value) == OK:
                data = buf.raw
        self.f["fmi2FreeFMUstate"](inst.h, byref(st))
        return data

    def check_header(self, inst, data, where):
        h = header(data)
        if h is None:
            self.finding("header", where, "serialized state header does not parse")
            return
        mode, t, start, stop = h
        if mode != inst.mode or bits(t) != bits(inst.time):
            self.finding("header", where,
                         f"state header says {MODE_NAMES[mode] if mode < 6 else mode} at "
                         f"t = {t!r}, the fuzzer expects {MODE_NAMES[inst.mode]} at "
                         f"t = {inst.time!r}")

    def check_finite(self, inst, obs, where):
        if obs and obs.get("real") and obs["real"][1] is not None:
            vrs = self.obs_init if inst.mode == INIT else self.obs_all
            bad = [(self.lib.variables[vr].name, x) for vr, x in zip(vrs, obs["real"][1])
                   if not math.isfinite(x)]
            if bad:
                self.finding("nonfinite", where, f"after fmi2OK: {bad[:4]}")

    def check_time(self, inst, obs, where):
        if obs and "time" in obs:
            s, t = obs["time"]
            if s != OK:
                self.finding("time-lost", where,
                             f"fmi2GetRealStatus(fmi2LastSuccessfulTime) returned "
                             f"{s} in {MODE_NAMES[inst.mode]}")
            elif bits(t) != bits(inst.time):
                self.finding("time-lost", where,
                             f"fmi2LastSuccessfulTime = {t!r}, accepted steps sum to "
                             f"{inst.time!r}")

    # ---------------------------------------------------------------- one checked call
    def call(self, inst, name, args, desc, klass, expect_refusal=False, on_result=None):
        """Calls `name` on `inst` and checks the invariants. klass: the row of ALLOWED.
        on_result(status) updates the fuzzer's model of the instance after success."""
        before = inst.last_obs if hasattr(inst, "last_obs") else self.observe(inst)
        legal = inst.mode in ALLOWED[klass]
        snap = None
        if (name not in GETTERS and (expect_refusal or not legal
                                     or self.rng.random() < self.snap_fraction)):
            snap = self.snapshot(inst)
            if snap is not None:
                self.check_header(inst, snap, "before " + desc)
        mode0, time0 = inst.mode, inst.time
        s = self.raw(name, inst.h, *args, desc=f"#{inst.h >> 4} {desc}")
        result = s
        if not legal and s != ERROR:
            self.finding("illegal-accepted", name,
                         f"{desc} in state {MODE_NAMES[mode0]} returned {s}")
        # fmi2Error of a legal fmi2DoStep with valid arguments is a model failure: the
        # instance is then in the error state.
        step_error = name == "fmi2DoStep" and legal and not expect_refusal
        refusal = s == ERROR and name != "fmi2ExitInitializationMode" and not step_error
        if s in (OK, WARNING) and on_result is not None and legal:
            on_result(s)
        elif name == "fmi2ExitInitializationMode" and s == ERROR and legal:
            inst.mode = ERROR_MODE
        elif step_error and s == ERROR:
            inst.mode = ERROR_MODE
            self.count("step-error")
        elif name == "fmi2DoStep" and s == DISCARD:
            inst.mode = STEP_FAILED
        if self.inject == "refusal" and refusal and self.real_inputs and inst.mode in (
                INSTANTIATED, INIT, STEP_COMPLETE):
            vr = (c_uint * 1)(self.real_inputs[0].vr)
            self.f["fmi2SetReal"](inst.h, vr, 1, (c_double * 1)(0.125))
        after = self.observe(inst)
        inst.last_obs = after
        if refusal:
            self.count("refused")
            if before != after and not _same_nan(before, after):
                self.finding("refusal-changed", name,
                             f"{desc} was refused but the readable values changed: "
                             f"{_diff(before, after, self.lib, inst)}")
            if snap is not None:
                snap2 = self.snapshot(inst)
                if snap2 != snap:
                    self.finding("refusal-changed", name,
                                 f"{desc} was refused but the serialized FMU state changed "
                                 f"({len(snap)} -> {len(snap2 or b'')} bytes)")
        elif s == DISCARD and name == "fmi2DoStep":
            self.count("discard")
            if inst.time != time0:
                self.finding("discard-moved", name, "time moved")
            if before and after and before.get("real") and after.get("real") \
                    and before["real"][1] and after["real"][1]:
                worst = max((abs(a - b) / max(abs(a), abs(b), 1e-300)
                             for a, b in zip(before["real"][1], after["real"][1])
                             if a != b), default=0.0)
                if worst > 1e-9:
                    self.finding("discard-moved", name,
                                 f"{desc}: outputs moved by relative {worst:.3g} after the "
                                 f"discarded step")
        elif s in (OK, WARNING):
            self.check_finite(inst, after, desc)
        self.check_time(inst, after, desc)
        if self.recording is not None:
            self.recording.append((name, s, _freeze(after)))
        return result

    # ---------------------------------------------------------------- instances
    def instantiate(self, good=True):
        self.env_counter = getattr(self, "env_counter", 0) + 1  # unique per instance
        env = self.env_counter if self.rng.random() < 0.8 else None
        name, kind, guid = b"fuzz", CO_SIMULATION, self.lib.guid.encode()
        null_cb = null_logger = False
        bad = None
        if not good:
            bad = self.rng.choice(["guid", "guid-null", "type", "name-null", "name-empty",
                                   "callbacks-null"])
            if bad == "guid":
                guid = b"{00000000-0000-0000-0000-000000000000}"
            elif bad == "guid-null":
                guid = None
            elif bad == "type":
                kind = self.rng.choice([MODEL_EXCHANGE, 2, -1])
            elif bad == "name-null":
                name = None
            elif bad == "name-empty":
                name = b""
            else:
                null_cb = True
        elif self.rng.random() < 0.1:
            null_logger = True
        cb = self.callbacks(env, null_logger)
        self._keep = getattr(self, "_keep", []) + [cb]
        logging_on = int(self.rng.random() < 0.15)
        res = self.lib.dir.encode() if self.rng.random() < 0.5 else None
        h = self.raw("fmi2Instantiate", name, kind, guid, res,
                     None if null_cb else byref(cb), 0, logging_on,
                     desc=f"fmi2Instantiate({bad or 'valid'}, loggingOn={logging_on})")
        if bad is not None:
            if h:
                self.finding("illegal-accepted", "fmi2Instantiate",
                             f"instantiate with bad {bad} returned a handle")
                self.raw("fmi2FreeInstance", h)
            return None
        if not h:
            self.finding("instantiate-failed", "fmi2Instantiate", "valid call returned NULL")
            return None
        inst = Inst(h, env)
        if env is not None:
            self.envs[env] = inst
        self.insts.append(inst)
        inst.last_obs = self.observe(inst)
        return inst

    def free(self, inst):
        for st in inst.states:
            p = c_void_p(st[0])
            self.raw("fmi2FreeFMUstate", inst.h, byref(p), desc="fmi2FreeFMUstate")
        inst.states = []
        self.raw("fmi2FreeInstance", inst.h)
        inst.alive = False
        self.insts.remove(inst)
        self.dead.append(inst.h)

    # ---------------------------------------------------------------- actions
    def vr_sample(self, want_type, n=None):
        """A list of value references: mostly of `want_type`, sometimes unknown or of
        another type."""
        rng = self.rng
        n = rng.choice([1, 1, 1, 2, 3, 0]) if n is None else n
        out, bad = [], False
        for _ in range(n):
            r = rng.random()
            if r < 0.85 and self.by_type[want_type]:
                out.append(rng.choice(self.by_type[want_type]).vr)
            elif r < 0.93:
                out.append(rng.choice([self.lib.max_vr + 1, 2**31, 2**32 - 1, 1000]))
                bad = True
            else:
                other = [v for v in self.lib.variables if v.type != want_type]
                if other:
                    out.append(rng.choice(other).vr)
                    bad = True
        return out, bad

    def real_value(self, v):
        rng = self.rng
        if rng.random() < 0.08:
            return rng.choice(self.extremes)
        if v is not None and v.causality == "input":
            return self.profile.input_value(rng, v)
        if v is not None and v.start is not None:
            try:
                return float(v.start) * (1 + rng.uniform(-0.01, 0.01))
            except ValueError:
                pass
        return rng.uniform(-1, 1)

    def act_set(self, inst, typ=None, named=None):
        rng = self.rng
        if named is not None:
            name, value = named
            v = self.lib.by_name.get(name)
            if v is None:
                return
            vrs, values, typ, bad = [v.vr], [value], v.type, False
        else:
            typ = typ or rng.choice(["Real"] * 6 + ["Integer", "Boolean", "String"])
            if typ == "Real" and inst.mode == STEP_COMPLETE and rng.random() < 0.85:
                vs = rng.sample(self.real_inputs, rng.randint(1, min(3, len(self.real_inputs))))
                vrs, bad = [v.vr for v in vs], False
            else:
                vrs, bad = self.vr_sample(typ)
            values = []
            for vr in vrs:
                v = self.lib.variables[vr] if vr <= self.lib.max_vr else None
                if typ == "Real":
                    values.append(self.real_value(v))
                elif typ == "Integer":
                    if v is not None and v.type == "Integer" and v.min is not None \
                            and rng.random() < 0.8:
                        values.append(rng.randint(int(v.min), int(v.max)))
                    else:
                        values.append(rng.choice(EXTREME_INTS))
                elif typ == "Boolean":
                    values.append(rng.choice([0, 1, 1, 2, -1]))
                else:
                    values.append(rng.choice(["", "fixed-mass:1,fixed-pinned:1", "%s%n%x%%",
                                              "garbage", "x" * 5000, None, "180,180",
                                              "\u00e9:1", "fixed-free:9"]))
        n = len(vrs)
        null_array = n > 0 and rng.random() < 0.03
        if typ == "Real":
            arr = (c_double * max(n, 1))(*values)
        elif typ in ("Integer", "Boolean"):
            arr = (c_int * max(n, 1))(*[int(x) for x in values])
        else:
            arr = (c_char_p * max(n, 1))(*[None if x is None else x.encode() for x in values])
        vr_arr = (c_uint * max(n, 1))(*vrs)
        fname = "fmi2Set" + typ
        desc = f"{fname}({_names(self.lib, vrs)} = {_short(values)})"
        expect = bad or null_array or any(x is None for x in values) or (
            typ == "Real" and any(not math.isfinite(x) for x in values))
        self.call(inst, fname, (None if null_array else vr_arr, n, arr), desc, "set",
                  expect_refusal=expect)

    def act_get(self, inst, typ=None):
        rng = self.rng
        typ = typ or rng.choice(["Real"] * 4 + ["Integer", "Boolean", "String"])
        if typ == "Real" and inst.mode == INIT and rng.random() < 0.8:
            vrs, bad = [rng.choice(self.obs_init)], False  # do not build the model each time
        else:
            vrs, bad = self.vr_sample(typ)
        n = len(vrs)
        ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p}[typ]
        out = (ctype * max(n, 1))()
        null_out = n > 0 and rng.random() < 0.03
        fname = "fmi2Get" + typ
        s = self.call(inst, fname, ((c_uint * max(n, 1))(*vrs), n, None if null_out else out),
                      f"{fname}({_names(self.lib, vrs)})", "get", expect_refusal=bad)
        if s in (OK, WARNING) and typ == "Real":
            vals = list(out)[:n]
            if any(not math.isfinite(x) for x in vals):
                self.finding("nonfinite", fname, f"{_names(self.lib, vrs)} = {vals}")
            if self.recording is not None:
                self.recording.append(("values", tuple(bits(x) for x in vals)))
        if s in (OK, WARNING) and typ == "String":
            _ = [out[i] for i in range(n)]  # the pointers must be readable

    def act_input_derivatives(self, inst):
        rng = self.rng
        vrs, bad = self.vr_sample("Real")
        if rng.random() < 0.7 and self.real_inputs:
            vrs, bad = [rng.choice(self.real_inputs).vr], False
        n = len(vrs)
        orders = [rng.choice([1, 1, 1, 1, 0, 2, 3, -1]) for _ in vrs]
        values = [rng.uniform(-100, 100) if rng.random() < 0.9 else rng.choice(self.extremes)
                  for _ in vrs]
        if self.lib.identifier == "MillingForce":
            values = [x * 1e-5 if math.isfinite(x) else x for x in values]
        self.call(inst, "fmi2SetRealInputDerivatives",
                  ((c_uint * max(n, 1))(*vrs), n, (c_int * max(n, 1))(*orders),
                   (c_double * max(n, 1))(*values)),
                  f"fmi2SetRealInputDerivatives({_names(self.lib, vrs)}, orders {orders}, "
                  f"{_short(values)})", "fmi2SetRealInputDerivatives",
                  expect_refusal=bad or any(o != 1 for o in orders))

    def act_output_derivatives(self, inst):
        rng = self.rng
        outs = [v for v in self.reals if v.causality == "output"]
        vrs = [rng.choice(outs).vr for _ in range(rng.randint(1, 3))]
        if rng.random() < 0.2:
            vrs, _ = self.vr_sample("Real")
        n = len(vrs)
        orders = [rng.choice([1, 1, 1, 2, 0, -1]) for _ in vrs]
        out = (c_double * max(n, 1))()
        s = self.call(inst, "fmi2GetRealOutputDerivatives",
                      ((c_uint * max(n, 1))(*vrs), n, (c_int * max(n, 1))(*orders), out),
                      f"fmi2GetRealOutputDerivatives({_names(self.lib, vrs)}, {orders})",
                      "fmi2GetRealOutputDerivatives")
        if s in (OK, WARNING):
            vals = list(out)[:n]
            if any(not math.isfinite(x) for x in vals):
                self.finding("nonfinite", "fmi2GetRealOutputDerivatives", f"{vals}")
            if self.recording is not None:
                self.recording.append(("values", tuple(bits(x) for x in vals)))

    def act_step(self, inst, sane=False):
        rng = self.rng
        t = inst.time
        lo, hi = self.profile.step_range
        h = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        kind = "valid"
        if not sane:
            r = rng.random()
            if r < 0.05:
                kind, h = "odd-h", rng.choice([0.0, -1e-5, NAN, INF, -INF, 1e-300, 5e-324,
                                               3.3e-7, 1.0000001e-5])
            elif r < 0.08:
                kind, t = "wrong-t", rng.choice([t + 1e-3, t - 1e-3, NAN, INF, t * 2 + 1,
                                                 t + 1e-6 * max(1.0, abs(t))])
            elif r < 0.10:
                kind, t = "t-within-tolerance", t + 5e-10 * max(1.0, abs(t))
            elif r < 0.11 and inst.stop is not None:
                kind, h = "huge-h (stopTime defined)", rng.choice([1e3, 1e300])
        refuse = kind in ("wrong-t", "huge-h (stopTime defined)") or (
            kind == "odd-h" and not (math.isfinite(h) and h > 0))
        if inst.stop is not None and t + h > inst.stop + 1e-9 * max(abs(inst.stop), 1.0):
            refuse = True

        def accepted(s):
            inst.time = t + h + (1e-12 if self.inject == "time" else 0.0)
            inst.mode = STEP_COMPLETE

        s = self.call(inst, "fmi2DoStep", (t, h, rng.choice([0, 1])),
                      f"fmi2DoStep({t!r}, {h!r}) [{kind}]", "fmi2DoStep",
                      expect_refusal=refuse, on_result=accepted)
        if s == OK:
            self.count("steps-ok")
        return s

    def act_setup(self, inst):
        rng = self.rng
        tol_def = rng.random() < 0.5
        tol = rng.choice([1e-6, 1e-4, 1e-8]) if rng.random() < 0.9 else rng.choice(
            [0.0, -1.0, NAN, INF])
        start = rng.choice([0.0, 0.0, 0.0, 1.0, 1e-3]) if rng.random() < 0.95 else \
            rng.choice([NAN, INF, -1e300])
        stop_def = rng.random() < 0.3
        stop = start + rng.choice([0.01, 0.1, 1.0]) if rng.random() < 0.9 else rng.choice(
            [start - 1.0, NAN, INF])

        def done(s):
            inst.start = inst.time = start
            inst.stop = stop if stop_def else None

        self.call(inst, "fmi2SetupExperiment", (int(tol_def), tol, start, int(stop_def), stop),
                  f"fmi2SetupExperiment(tol={tol if tol_def else '-'}, start={start}, "
                  f"stop={stop if stop_def else '-'})", "fmi2SetupExperiment", on_result=done)

    def act_simple(self, inst, name):
        def done(s):
            if name == "fmi2EnterInitializationMode":
                inst.mode = INIT
            elif name == "fmi2ExitInitializationMode":
                inst.mode = STEP_COMPLETE
                inst.time = inst.start
                self.count("initialized")
            elif name == "fmi2Terminate":
                inst.mode = TERMINATED_MODE
            elif name == "fmi2Reset":
                inst.mode, inst.time, inst.start, inst.stop = INSTANTIATED, 0.0, 0.0, None
        klass = name if name in ALLOWED else "state"
        self.call(inst, name, (), name, klass, on_result=done)

    def act_status(self, inst):
        rng = self.rng
        which = rng.choice(["fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
                            "fmi2GetBooleanStatus", "fmi2GetStringStatus"])
        kind = rng.choice([0, 1, 2, 3, 2, 7, -1])
        ctype = {"fmi2GetStatus": c_int, "fmi2GetRealStatus": c_double,
                 "fmi2GetIntegerStatus": c_int, "fmi2GetBooleanStatus": c_int,
                 "fmi2GetStringStatus": c_char_p}[which]
        out = ctype()
        s = self.call(inst, which, (kind, None if rng.random() < 0.03 else byref(out)),
                      f"{which}({kind})", "status")
        if s == OK and which == "fmi2GetRealStatus" and kind == LAST_SUCCESSFUL_TIME \
                and bits(out.value) != bits(inst.time):
            self.finding("time-lost", which, f"{out.value!r} != {inst.time!r}")

    def act_debug_logging(self, inst):
        rng = self.rng
        cats = rng.sample(self.lib.categories, rng.randint(0, len(self.lib.categories)))
        if rng.random() < 0.2:
            cats.append("logNoSuchCategory")
        n = len(cats)
        arr = (c_char_p * max(n, 1))(*[c.encode() for c in cats])
        null = n > 0 and rng.random() < 0.1
        self.call(inst, "fmi2SetDebugLogging", (rng.choice([0, 1]), n, None if null else arr),
                  f"fmi2SetDebugLogging({cats})", "fmi2SetDebugLogging")

    # ---------------------------------------------------------------- FMU states
    def act_get_state(self, inst, overwrite=False):
        p = c_void_p(inst.states[-1][0] if overwrite and inst.states else None)
        shadow = (inst.mode, inst.time, inst.start, inst.stop)
        s = self.call(inst, "fmi2GetFMUstate", (byref(p),),
                      f"fmi2GetFMUstate({'overwrite' if overwrite else 'new'})", "state")
        if s == OK:
            if overwrite and inst.states:
                inst.states[-1] = [p.value, shadow, None]
            else:
                inst.states.append([p.value, shadow, None])
            self.count("states-got")
        return s

    def act_serialize(self, inst, st):
        size = c_size_t()
        s = self.call(inst, "fmi2SerializedFMUstateSize", (c_void_p(st[0]), byref(size)),
                      "fmi2SerializedFMUstateSize", "state")
        if s != OK:
            return None
        n = size.value
        short = self.rng.random() < 0.05
        buf = ctypes.create_string_buffer(max(n - 1 if short else n, 1))
        s = self.call(inst, "fmi2SerializeFMUstate",
                      (c_void_p(st[0]), buf, n - 1 if short else n),
                      f"fmi2SerializeFMUstate({'short buffer' if short else n})", "state",
                      expect_refusal=short)
        if s == OK:
            data = buf.raw[:n]
            st[2] = data
            if header(data) is None or header(data)[0] != st[1][0] or \
                    bits(header(data)[1]) != bits(st[1][1]):
                self.finding("header", "fmi2SerializeFMUstate",
                             f"serialized header {header(data)} vs saved {st[1]}")
            inst.blobs.append((data, st[1]))
            self.count("serialized")
            return data
        return None

    def corrupt(self, data):
        rng = self.rng
        how = rng.choice(["flip", "flip", "truncate", "extend", "nan-patch", "random",
                          "zero-length", "header-mode", "other-fmu"])
        b = bytearray(data)
        if how == "flip":
            for _ in range(rng.randint(1, 3)):
                i = rng.randrange(len(b))
                b[i] ^= 1 << rng.randrange(8)
        elif how == "truncate":
            b = b[:rng.randrange(len(b))]
        elif how == "extend":
            b += bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif how == "nan-patch":
            i = rng.randrange(max(len(b) - 8, 1))
            b[i:i + 8] = struct.pack("<d", rng.choice([NAN, INF, -INF, 1e300]))
        elif how == "random":
            b = bytearray(rng.randrange(256) for _ in range(rng.randint(0, 64)))
        elif how == "zero-length":
            b = bytearray()
        elif how == "header-mode":
            n = struct.unpack_from("<I", b, 12)[0]
            b[16 + n] = rng.choice([0, 1, 3, 4, 5, 6, 255])
        else:
            b[0:8] = b"MILLFRCS" if self.lib.identifier != "MillingForce" else b"PKMFLEXS"
        return bytes(b), how

    def act_deserialize(self, inst, data=None, shadow=None, corrupt=False):
        rng = self.rng
        if data is None:
            if not inst.blobs:
                return None
            data, shadow = rng.choice(inst.blobs)
        how = "intact"
        if corrupt:
            data, how = self.corrupt(data)
        buf = ctypes.create_string_buffer(data, max(len(data), 1))
        p = c_void_p(inst.states[-1][0] if inst.states and rng.random() < 0.1 else None)
        reuse = p.value is not None
        s = self.call(inst, "fmi2DeSerializeFMUstate",
                      (None if how == "zero-length" and rng.random() < 0.5 else buf,
                       len(data), byref(p)),
                      f"fmi2DeSerializeFMUstate({how}, {len(data)} bytes)", "state",
                      expect_refusal=corrupt)
        if s == OK:
            h = header(data)
            if h is None:
                self.finding("header", "fmi2DeSerializeFMUstate",
                             f"accepted bytes ({how}) whose header does not parse")
                return None
            if how != "intact":
                self.count("corrupt-accepted")
            sh = (h[0], h[1], h[2], h[3])
            if reuse:
                inst.states[-1] = [p.value, sh, data]
            else:
                inst.states.append([p.value, sh, data])
            return inst.states[-1]
        if how != "intact":
            self.count("corrupt-refused")
        return None

    def act_set_state(self, inst, st=None):
        rng = self.rng
        if st is None:
            if not inst.states or rng.random() < 0.05:
                token, shadow = rng.choice([None, 12345, 16]), None
            else:
                token, shadow, _ = rng.choice(inst.states)
        else:
            token, shadow, _ = st

        def done(s):
            inst.mode, inst.time, inst.start, inst.stop = shadow
            if inst.mode >= 6:
                self.finding("header", "fmi2SetFMUstate", f"restored mode {inst.mode}")

        s = self.call(inst, "fmi2SetFMUstate", (c_void_p(token),), "fmi2SetFMUstate", "state",
                      expect_refusal=shadow is None,
                      on_result=done if shadow is not None else None)
        if s == OK and shadow is None:
            self.finding("illegal-accepted", "fmi2SetFMUstate", f"unknown state {token}")
        if s == OK:
            self.count("states-set")
        return s

    def act_free_state(self, inst):
        rng = self.rng
        if inst.states and rng.random() < 0.85:
            st = inst.states.pop(rng.randrange(len(inst.states)))
            p = c_void_p(st[0])
        else:
            p = c_void_p(rng.choice([None, 4242]))
        self.call(inst, "fmi2FreeFMUstate", (byref(p),), "fmi2FreeFMUstate", "state",
                  expect_refusal=p.value == 4242)

    # ---------------------------------------------------------------- stale handles
    def act_stale(self):
        rng = self.rng
        h = rng.choice(self.dead + [None, 0xdeadbee0])
        name = rng.choice(["fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2Reset",
                           "fmi2Terminate", "fmi2GetFMUstate", "fmi2FreeInstance",
                           "fmi2SetDebugLogging", "fmi2GetRealStatus"])
        vr, x = (c_uint * 1)(0), (c_double * 1)(0.0)
        args = {"fmi2DoStep": (0.0, 1e-5, 1), "fmi2GetReal": (vr, 1, x),
                "fmi2SetReal": (vr, 1, x), "fmi2Reset": (), "fmi2Terminate": (),
                "fmi2GetFMUstate": (byref(c_void_p()),), "fmi2FreeInstance": (),
                "fmi2SetDebugLogging": (1, 0, None),
                "fmi2GetRealStatus": (2, byref(c_double()))}[name]
        s = self.raw(name, h, *args, desc=f"{name} on a freed/NULL/forged handle")
        self.count("stale")
        if name != "fmi2FreeInstance" and s != ERROR:
            self.finding("stale-accepted", name, f"returned {s}")

    # ---------------------------------------------------------------- the sequence
    def initialize(self, inst):
        """The usual road to a running model: setup, enter, parameters, exit."""
        if self.rng.random() < 0.9:
            self.act_setup(inst)
        self.act_simple(inst, "fmi2EnterInitializationMode")
        for name, value in self.profile.good_parameters(self.rng):
            self.act_set(inst, named=(name, value))
        if self.rng.random() < 0.1:
            self.act_set(inst)  # maybe an extreme parameter
        self.act_simple(inst, "fmi2ExitInitializationMode")

    def choose(self, inst):
        rng, m = self.rng, inst.mode
        r = rng.random()
        if m == INSTANTIATED:
            if r < 0.55:
                return self.initialize(inst)
            if r < 0.7:
                return self.act_set(inst)
            if r < 0.75:
                return self.act_setup(inst)
            if r < 0.8:
                return self.act_simple(inst, "fmi2EnterInitializationMode")
        elif m == INIT:
            if r < 0.4:
                return self.act_simple(inst, "fmi2ExitInitializationMode")
            if r < 0.7:
                return self.act_set(inst)
            if r < 0.8:
                return self.act_get(inst)
        elif m == STEP_COMPLETE:
            if r < 0.40:
                return self.act_step(inst)
            if r < 0.55:
                return self.act_set(inst, "Real")
            if r < 0.60:
                return self.act_set(inst)
            if r < 0.66:
                return self.act_get(inst)
            if r < 0.70:
                return self.act_input_derivatives(inst)
            if r < 0.72:
                return self.act_output_derivatives(inst)
            if r < 0.75:
                return self.act_status(inst)
            if r < 0.80:
                return self.act_get_state(inst, overwrite=rng.random() < 0.2)
            if r < 0.83 and inst.states:
                return self.act_serialize(inst, rng.choice(inst.states))
            if r < 0.85:
                return self.act_deserialize(inst, corrupt=rng.random() < 0.6)
            if r < 0.88:
                return self.act_set_state(inst)
            if r < 0.89:
                return self.act_free_state(inst)
            if r < 0.90:
                return self.act_simple(inst, "fmi2Terminate")
            if r < 0.91:
                return self.act_simple(inst, "fmi2Reset")
            if r < 0.92:
                return self.act_debug_logging(inst)
            if r < 0.93:
                inst.reenter = True
                return self.act_step(inst, sane=True)
        elif m == STEP_FAILED:
            if r < 0.45:
                return self.act_set_state(inst)
            if r < 0.6:
                return self.act_simple(inst, "fmi2Reset")
            if r < 0.7:
                return self.act_simple(inst, "fmi2Terminate")
            if r < 0.8:
                return self.act_get(inst)
        elif m in (TERMINATED_MODE, ERROR_MODE):
            if r < 0.4:
                return self.act_simple(inst, "fmi2Reset")
            if r < 0.6:
                return self.act_set_state(inst)
            if r < 0.7:
                return self.act_get(inst)
            if r < 0.75:
                return self.act_deserialize(inst, corrupt=rng.random() < 0.5)
        # anything, whatever the state (most of it illegal or refused here)
        return self.act_any(inst)

    def act_any(self, inst):
        rng = self.rng
        pick = rng.randrange(14)
        if pick == 0:
            return self.act_step(inst)
        if pick == 1:
            return self.act_set(inst)
        if pick == 2:
            return self.act_get(inst)
        if pick == 3:
            return self.act_input_derivatives(inst)
        if pick == 4:
            return self.act_output_derivatives(inst)
        if pick == 5:
            return self.act_status(inst)
        if pick == 6:
            return self.act_simple(inst, rng.choice(
                ["fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
                 "fmi2CancelStep"]))
        if pick == 7:
            return self.act_setup(inst)
        if pick == 8:
            return self.act_get_state(inst)
        if pick == 9:
            return self.act_debug_logging(inst)
        if pick == 10:
            return self.act_free_state(inst)
        if pick == 11:
            n = 1
            out = (c_double * n)()
            vr = (c_uint * n)(0)
            return self.call(inst, "fmi2GetDirectionalDerivative",
                             (vr, n, vr, n, (c_double * n)(1.0), out),
                             "fmi2GetDirectionalDerivative", "get", expect_refusal=True)
        if pick == 12:
            return self.act_set_state(inst)
        return self.act_deserialize(inst, corrupt=True)

    def replay_check(self, inst, k):
        """restore = replay, serialize/deserialize = set, and into a fresh instance."""
        rng = self.rng
        method = self.lib.by_name.get("solver.method")
        if "radau-replay" in self.exclude and method is not None:
            x = c_int()
            if self.raw("fmi2GetInteger", inst.h, (c_uint * 1)(method.vr), 1, byref(x),
                        desc="fmi2GetInteger(solver.method)") != OK or x.value == 1:
                return
        if self.act_get_state(inst) != OK:
            return
        st = inst.states[-1]
        data = self.act_serialize(inst, st)
        sub_seed = rng.randrange(2**31)

        def segment(target):
            self.recording = []
            saved_rng, self.rng = self.rng, random.Random(sub_seed)
            try:
                for _ in range(k):
                    if target.mode != STEP_COMPLETE:
                        break
                    r = self.rng.random()
                    if r < 0.45:
                        self.act_step(target)
                    elif r < 0.7:
                        self.act_set(target, "Real")
                    elif r < 0.8:
                        self.act_input_derivatives(target)
                    elif r < 0.9:
                        self.act_get(target, "Real")
                    else:
                        self.act_output_derivatives(target)
                return self.recording
            finally:
                self.rng = saved_rng
                self.recording = None

        first = segment(inst)
        self.count("replays")
        if self.act_set_state(inst, st) != OK:
            self.finding("replay", "fmi2SetFMUstate", "the saved state could not be set")
            return
        if self.inject == "replay" and self.real_inputs:
            vr = (c_uint * 1)(self.real_inputs[0].vr)
            self.f["fmi2SetReal"](inst.h, vr, 1, (c_double * 1)(0.5))
        second = segment(inst)
        if first != second:
            self.finding("replay", "fmi2SetFMUstate",
                         f"replay after fmi2SetFMUstate differs: {_first_diff(first, second)}")
        if data is None:
            return
        st2 = self.act_deserialize(inst, data=data, shadow=st[1])
        if st2 is None:
            self.finding("roundtrip", "fmi2DeSerializeFMUstate", "own bytes refused")
            return
        again = self.act_serialize(inst, st2)
        if again is not None and again != data:
            self.finding("roundtrip", "fmi2SerializeFMUstate",
                         f"serialize(deserialize(B)) != B ({len(data)} vs {len(again)} bytes)")
        if self.act_set_state(inst, st2) == OK:
            third = segment(inst)
            if first != third:
                self.finding("replay", "fmi2DeSerializeFMUstate",
                             f"replay after deserialize+set differs: "
                             f"{_first_diff(first, third)}")
        if rng.random() < 0.5:
            fresh = self.instantiate()
            if fresh is None:
                return
            if rng.random() < 0.5:  # a fresh instance with other parameters, initialized
                self.initialize(fresh)
            st3 = self.act_deserialize(fresh, data=data, shadow=st[1])
            if st3 is not None and self.act_set_state(fresh, st3) == OK:
                fourth = segment(fresh)
                if first != fourth:
                    self.finding("replay", "fmi2DeSerializeFMUstate",
                                 f"replay in a fresh instance differs: "
                                 f"{_first_diff(first, fourth)}")
            else:
                self.finding("replay", "fmi2DeSerializeFMUstate",
                             "own bytes could not be restored into a fresh instance")
            self.free(fresh)

    def run(self):
        rng = self.rng
        try:
            v = self.raw("fmi2GetVersion")
            p = self.raw("fmi2GetTypesPlatform")
            if v != b"2.0" or p != b"default":
                self.finding("version", "fmi2GetVersion", f"{v!r} {p!r}")
            if rng.random() < 0.1:
                self.instantiate(good=False)
            main = self.instantiate()
            replay_at = (rng.randint(5, max(6, self.max_calls // 2))
                         if rng.random() < self.replay_fraction else None)
            while self.ncalls < self.max_calls:
                if main is None or not main.alive:
                    main = self.instantiate(good=rng.random() < 0.9)
                    continue
                r = rng.random()
                if r < 0.01:
                    self.free(main)
                    continue
                if r < 0.03:
                    self.act_stale()
                    continue
                if r < 0.04 and len(self.insts) < 3:
                    other = self.instantiate(good=rng.random() < 0.7)
                    if other is not None and rng.random() < 0.5:
                        self.initialize(other)
                    continue
                if r < 0.07 and len(self.insts) > 1:
                    self.choose(rng.choice([i for i in self.insts if i is not main]))
                    continue
                if replay_at is not None and self.ncalls >= replay_at \
                        and main.mode == STEP_COMPLETE:
                    replay_at = None
                    self.replay_check(main, rng.randint(3, 12))
                    continue
                self.choose(main)
            for inst in list(self.insts):
                if inst.mode in (STEP_COMPLETE, STEP_FAILED) and rng.random() < 0.5:
                    self.act_simple(inst, "fmi2Terminate")
                self.free(inst)
            self.count("sequences-reached-step",
                       1 if self.cov.get("steps-ok", 0) > 0 else 0)
        finally:
            for inst in list(self.insts):
                self.f["fmi2FreeInstance"](inst.h)
            self.insts = []
        return self.findings


def _freeze(obs):
    if obs is None:
        return None
    out = []
    for k in sorted(obs):
        s, v = obs[k]
        if isinstance(v, tuple):
            v = tuple(bits(x) for x in v)
        elif isinstance(v, float):
            v = bits(v)
        out.append((k, s, v))
    return tuple(out)


def _same_nan(a, b):
    return _freeze(a) == _freeze(b)


def _diff(a, b, lib, inst):
    if not a or not b:
        return f"{a is None} -> {b is None}"
    out = []
    for k in sorted(set(a) | set(b)):
        if a.get(k) != b.get(k):
            if k == "real" and a.get(k) and b.get(k) and a[k][1] and b[k][1]:
                vrs = lib.variables
                names = [vrs[i].name for i, (x, y) in enumerate(zip(a[k][1], b[k][1]))
                         if bits(x) != bits(y)] if len(a[k][1]) == len(vrs) else ["..."]
                out.append(f"{names[:5]}")
            else:
                out.append(f"{k}: {a.get(k)} -> {b.get(k)}")
    return "; ".join(out)


def _first_diff(a, b):
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"record {i}: {str(x)[:200]} vs {str(y)[:200]}"
    return f"lengths {len(a)} vs {len(b)}"


def _names(lib, vrs):
    return ",".join(lib.variables[v].name if v <= lib.max_vr else f"vr{v}" for v in vrs)


def _short(values):
    return "[" + ", ".join(repr(x)[:24] for x in values) + "]"


# ------------------------------------------------------------------- the runner

class Watch:
    """Shared with the parent: the sequence and call running now and since when."""

    def __init__(self, ctx):
        self.seq = ctx.RawValue("q", -1)
        self.call = ctx.RawValue("q", 0)
        self.since = ctx.RawValue("d", 0.0)
        self.desc = ctx.RawArray("c", 400)

    def begin(self, n, desc):
        self.call.value = n
        self.desc.value = desc.encode("utf-8", "replace")[:399]
        self.since.value = time.monotonic()

    def end(self):
        self.since.value = 0.0


def _worker(fmu, seeds, calls, opts, watch, conn):
    lib = FmuLib(fmu)
    try:
        for i, seed in seeds:
            watch.seq.value = i
            seq = Sequence(lib, seed, calls, watch=watch, **opts)
            try:
                seq.run()
            except Exception as e:  # a bug of the fuzzer: reported, never silent
                seq.finding("fuzzer-error", "fuzzer", f"{type(e).__name__}: {e}")
            watch.end()
            conn.send(("done", i, seed, seq.ncalls, seq.findings, seq.cov))
    finally:
        conn.send(("exit",))
        lib.close()


class Report:
    def __init__(self, fmu):
        self.fmu = fmu
        self.sequences = 0
        self.calls = 0
        self.findings = []
        self.coverage = {}
        self.wall = 0.0

    def add(self, ncalls, findings, cov):
        self.sequences += 1
        self.calls += ncalls
        self.findings.extend(findings)
        for k, v in cov.items():
            self.coverage[k] = self.coverage.get(k, 0) + v

    def kinds(self):
        out = {}
        for f in self.findings:
            out[f["kind"]] = out.get(f["kind"], 0) + 1
        return out

    def summary(self):
        c = self.coverage
        lines = [f"{os.path.basename(self.fmu)}: {self.sequences} sequences, {self.calls} calls, "
                 f"{len(self.findings)} findings {self.kinds() or ''} in {self.wall:.1f} s",
                 f"  coverage: initialized {c.get('initialized', 0)}, steps OK "
                 f"{c.get('steps-ok', 0)}, discarded {c.get('discard', 0)}, refused "
                 f"{c.get('refused', 0)}, sequences that stepped "
                 f"{c.get('sequences-reached-step', 0)}, states got {c.get('states-got', 0)} / "
                 f"set {c.get('states-set', 0)} / serialized {c.get('serialized', 0)}, "
                 f"corrupt bytes refused {c.get('corrupt-refused', 0)} / accepted "
                 f"{c.get('corrupt-accepted', 0)}, replay checks {c.get('replays', 0)}, "
                 f"re-entries {c.get('reentry', 0)}, stale-handle calls {c.get('stale', 0)}"]
        seen = set()
        for f in self.findings:
            key = (f["kind"], f["function"])
            if key in seen:
                continue
            seen.add(key)
            lines.append(f"  FINDING {f['kind']} in {f.get('where', f['function'])[:160]} (seed "
                         f"{f['seed']}, call {f['call']}): {f['detail'][:300]}")
        return "\n".join(lines)


class Fuzzer:
    """Runs seeded sequences in worker processes, with a watchdog for hangs and crashes."""

    def __init__(self, fmu, calls_per_sequence=60, budget=5.0, replay_fraction=0.25,
                 jobs=1, inject=None, progress=None, hang_margin=5.0, exclude=()):
        self.fmu = str(fmu)
        self.calls = calls_per_sequence
        self.budget = budget
        self.opts = {"budget": budget, "replay_fraction": replay_fraction, "inject": inject,
                     "exclude": tuple(exclude)}
        self.jobs = jobs
        self.progress = progress
        self.hang_limit = budget + hang_margin

    def run(self, sequences, seed=0, time_limit=None):
        ctx = multiprocessing.get_context("fork")
        report = Report(self.fmu)
        t0 = time.monotonic()
        todo = list(range(sequences))
        workers = []  # [process, conn, watch, remaining indices]

        def start(indices):
            watch = Watch(ctx)
            parent, child = ctx.Pipe(duplex=False)
            p = ctx.Process(target=_worker, args=(self.fmu, [(i, seed + i) for i in indices],
                                                   self.calls, self.opts, watch, child),
                            daemon=True)
            p.start()
            child.close()
            workers.append([p, parent, watch, list(indices)])

        for j in range(self.jobs):
            part = todo[j::self.jobs]
            if part:
                start(part)
        stopped = False
        while workers:
            if time_limit is not None and not stopped and time.monotonic() - t0 > time_limit:
                stopped = True
                for w in workers:
                    w[3] = w[3][:1]  # let the running sequences finish, start no more
            for w in list(workers):
                p, conn, watch, remaining = w
                dead = not p.is_alive()  # before draining: what a dead worker sent is read
                try:
                    while conn.poll(0.02):
                        msg = conn.recv()
                        if msg[0] == "done":
                            _, i, s, ncalls, findings, cov = msg
                            report.add(ncalls, findings, cov)
                            if i in remaining:
                                remaining.remove(i)
                            if stopped and not remaining:
                                p.kill()
                        elif msg[0] == "exit":
                            remaining.clear()
                except (EOFError, OSError):
                    pass
                since = watch.since.value
                hung = since > 0 and time.monotonic() - since > self.hang_limit
                if hung or (dead and remaining):
                    i = watch.seq.value
                    what = watch.desc.value.decode("utf-8", "replace")
                    if hung:
                        p.kill()
                        kind, detail = "hang", (f"call {watch.call.value} ({what}) did not "
                                                f"return within {self.hang_limit:.0f} s")
                    else:
                        kind, detail = "crash", (f"worker died (exit code {p.exitcode}) in "
                                                 f"call {watch.call.value} ({what})")
                    p.join()
                    report.add(watch.call.value, [{"kind": kind, "seed": seed + i,
                                                   "call": watch.call.value,
                                                   "function": what.split("(")[0],
                                                   "detail": detail}], {})
                    workers.remove(w)
                    rest = [x for x in remaining if x != i]
                    if rest and not stopped:
                        start(rest)
                    continue
                if dead or (not remaining and not p.is_alive()):
                    p.join()
                    workers.remove(w)
                elif not remaining:
                    p.join(timeout=5)
                    if p.is_alive():
                        p.kill()
                    workers.remove(w)
            if self.progress:
                self.progress(report, sequences, time.monotonic() - t0)
        report.wall = time.monotonic() - t0
        return report


def trace_one(fmu, seed, calls, **opts):
    """Runs one sequence in this process, printing every call (for reproducing)."""
    lib = FmuLib(fmu)
    try:
        seq = Sequence(lib, seed, calls, trace=print, **opts)
        seq.run()
        return seq
    finally:
        lib.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", required=True, action="append",
                    help="the FMU (give twice for both)")
    ap.add_argument("--sequences", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calls-per-sequence", type=int, default=60)
    ap.add_argument("--time-limit", type=float, default=None,
                    help="stop starting sequences after this many seconds (per FMU)")
    ap.add_argument("--budget", type=float, default=5.0, help="wall-clock budget of one call (s)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--replay-fraction", type=float, default=0.25)
    ap.add_argument("--exclude", action="append", default=[],
                    choices=["radau-replay", "command-replay"],
                    help="leave out a class of calls with a known open defect")
    ap.add_argument("--trace", action="store_true",
                    help="run the sequences in this process, printing every call")
    args = ap.parse_args(argv)
    total = 0
    for fmu in args.fmu:
        if args.trace:
            for i in range(args.sequences):
                seq = trace_one(fmu, args.seed + i, args.calls_per_sequence,
                                budget=args.budget, replay_fraction=args.replay_fraction,
                                exclude=args.exclude)
                print(f"sequence seed {args.seed + i}: {seq.ncalls} calls, "
                      f"{len(seq.findings)} findings")
                total += len(seq.findings)
            continue
        tty = sys.stderr.isatty()

        def progress(rep, n, dt, last=[0.0]):
            if tty and time.monotonic() - last[0] > 0.5:
                last[0] = time.monotonic()
                sys.stderr.write(f"\r{os.path.basename(fmu)}: {rep.sequences}/{n} sequences, "
                                 f"{rep.calls} calls, {len(rep.findings)} findings, {dt:.0f} s ")
                sys.stderr.flush()

        rep = Fuzzer(fmu, args.calls_per_sequence, args.budget, args.replay_fraction,
                     args.jobs, progress=progress, exclude=args.exclude).run(
                         args.sequences, args.seed,
                                                       args.time_limit)
        if tty:
            sys.stderr.write("\n")
        print(rep.summary())
        total += len(rep.findings)
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
