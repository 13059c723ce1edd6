"""Helpers shared by the fmpy tests, the main job and the fmpy benchmark: where the
built FMU and the pkm tool are, the paper's impulse as an fmpy input signal, and a
low-level driver that runs PkmFlex.fmu through fmpy's FMU2Slave with a capturing logger.
"""
import os
import pathlib
import shutil
import subprocess
import tempfile
from ctypes import byref

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU = pathlib.Path(os.environ.get("PKMFLEX_FMU", ROOT / "target" / "fmu" / "PkmFlex.fmu"))
PKM = pathlib.Path(os.environ.get("PKMFLEX_PKM", ROOT / "target" / "release" / "pkm"))

INPUTS = ([f"F_theta[{i}]" for i in (1, 2, 3)] + [f"F_d[{i}]" for i in (1, 2, 3)]
          + [f"F_tool[{i}]" for i in (1, 2, 3)])
# The motion commands (servo setpoints), zero in the experiments of the paper.
COMMANDS = ([f"tool.r_cmd[{i}]" for i in (1, 2, 3)] + [f"q_cmd.theta[{i}]" for i in (1, 2, 3)]
            + [f"q_cmd.d[{i}]" for i in (1, 2, 3)])
TOOL_DR = [f"tool.dr[{i}]" for i in (1, 2, 3)]
TOOL_R = [f"tool.r[{i}]" for i in (1, 2, 3)]

# MODEL.md Sec. 6: F = (1, 1, 10) N on the tooltip from t = 0.01 s for 0.1 ms.
PULSE_FORCE = (1.0, 1.0, 10.0)
PULSE_START = 0.01
PULSE_WIDTH = 1e-4


def impulse_signal(stop=0.05, start=PULSE_START, width=PULSE_WIDTH, force=PULSE_FORCE):
    """The paper's rectangular pulse on F_tool as an fmpy input table (every input
    listed, the motion commands at zero, so fmpy warns about none); the repeated times
    are fmpy's discontinuities."""
    rows = []
    for t, on in [(0.0, 0), (start, 0), (start, 1), (start + width, 1), (start + width, 0),
                  (stop, 0)]:
        rows.append((t, 0, 0, 0, 0, 0, 0, on * force[0], on * force[1], on * force[2])
                    + (0.0,) * len(COMMANDS))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in INPUTS + COMMANDS])


def pulse(t, start=PULSE_START, width=PULSE_WIDTH, force=PULSE_FORCE):
    """The paper's impulse on F_tool over the communication step starting at t: the
    right-hand value at a discontinuity, as fmpy applies an input table."""
    on = start - 1e-12 <= t < start + width - 1e-12
    return force if on else (0.0, 0.0, 0.0)


def require_fmu():
    if not FMU.exists():
        raise FileNotFoundError(
            f"{FMU} does not exist: build it with .ci/build-fmu (after .ci/setup)")
    return FMU


def pkm(*args):
    """Runs the pkm tool, returns its stdout."""
    return subprocess.run([str(PKM), *args], check=True, capture_output=True, text=True).stdout


def read_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def capturing_callbacks(owner):
    """fmi2CallbackFunctions whose logger appends (status, category, text) to
    `owner.messages` (looked up at each message, so the list may be replaced)."""
    def log(env, instance, status, category, message):
        owner.messages.append((status, category.decode(), message.decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: None)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
    from fmpy.logging import addLoggerProxy
    addLoggerProxy(byref(cb))
    return cb


class Driver:
    """One PkmFlex instance through fmpy's low-level FMU2Slave, with every log message
    kept in `messages` as (status, category, text)."""

    def __init__(self, fmu=None, name="pkm", guid=None, logging_on=False, unzipdir=None):
        fmu = str(fmu or require_fmu())
        self.md = read_model_description(fmu)
        self.own_dir = unzipdir is None
        self.dir = unzipdir or extract(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []
        self.callbacks = capturing_callbacks(self)
        self.fmu = FMU2Slave(guid=guid or self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)

    def init(self, params=None, start=0.0, tolerance=1e-6):
        """setupExperiment, initialization mode with `params` (name -> value), exit."""
        self.fmu.setupExperiment(tolerance=tolerance, startTime=start)
        self.fmu.enterInitializationMode()
        self.set_named(params or {})
        self.fmu.exitInitializationMode()
        return self

    def set_named(self, values):
        """Sets variables by name."""
        for name, value in values.items():
            v = next(x for x in self.md.modelVariables if x.name == name)
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                self.fmu.setString([v.valueReference], [str(value)])
        return self

    def get(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def errors(self):
        return [m for s, c, m in self.messages if s >= 3]

    def free(self):
        self.fmu.freeInstance()
        if self.own_dir:
            shutil.rmtree(self.dir, ignore_errors=True)


def run_points(drv, points, load, outputs, derivative=None):
    """Steps `drv` through the communication points, setting F_tool = load(t) (and its
    derivative if given) at each; returns the outputs at every point."""
    tool = [drv.vr[f"F_tool[{i}]"] for i in (1, 2, 3)]
    rows = [drv.get(outputs)]
    for t, t_next in zip(points[:-1], points[1:]):
        drv.fmu.setReal(tool, list(load(t)))
        if derivative is not None:
            drv.fmu.setRealInputDerivatives(tool, [1, 1, 1], list(derivative(t)))
        drv.fmu.doStep(t, t_next - t)
        rows.append(drv.get(outputs))
    return np.array(rows)


def grid(stop, step):
    """Communication points k*step, as fmpy computes them."""
    n = int(round(stop / step))
    return [k * step for k in range(n + 1)]


def tmpdir():
    return tempfile.mkdtemp(prefix="pkmflex-")
