"""A plant FMU as the kernel sees it: set inputs, ``step_to(t)``, read outputs.

Co-Simulation FMUs are stepped with ``fmi2DoStep``. Model-Exchange-only FMUs (or any
FMU with ``interface="me"``) are integrated here with the classical RK4 method over
equal sub-steps no longer than ``me_max_step``, inputs held over each communication
step (the same zero-order hold a Co-Simulation FMU applies).

Every FMI call made after instantiation goes through :meth:`Plant._call`, which turns
a status other than OK/warning into :class:`~corpet_cosim.errors.FmuCallError`
naming the agent, the FMU, the simulated time and the FMU's last log message.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2EventInfo,
)

from corpet_cosim.errors import FmuCallError, FmuError, Problem, SimulationError
from corpet_cosim.fmu.archive import FmuArchive

Interface = Literal["auto", "cs", "me"]

_C_DOUBLE_ARRAY = ctypes.c_double
_C_VR = ctypes.c_uint
_TRUE = 1
_FALSE = 0


class Plant:
    """One instance of a plant FMU, mapped by variable name.

    ``inputs`` are the names of the FMU inputs the kernel writes (the control input
    first, then optional others such as a disturbance); ``outputs`` the names it reads.
    """

    def __init__(
        self,
        archive: FmuArchive,
        *,
        agent: str,
        inputs: Sequence[str],
        outputs: Sequence[str],
        parameters: Mapping[str, float] | None = None,
        start: Mapping[str, float] | None = None,
        interface: Interface = "auto",
        me_max_step: float = 1e-3,
        start_time: float = 0.0,
    ) -> None:
        self.archive = archive
        self.agent = agent
        self.time = float(start_time)
        self.me_max_step = float(me_max_step)
        self._log: list[str] = []
        self.kind = self._pick_interface(interface)
        input_vars = [archive.variable(n, role="input", causalities=("input",)) for n in inputs]
        output_vars = [archive.variable(n, role="output", causalities=("output", "local")) for n in outputs]
        param_vars = {
            n: archive.variable(n, role="parameter", causalities=("parameter",)) for n in (parameters or {})
        }
        start_vars = {
            n: archive.variable(n, role="start value", causalities=("output", "local", "input", "parameter"))
            for n in (start or {})
        }
        self.input_names = tuple(inputs)
        self.output_names = tuple(outputs)
        self._in_vr = (_C_VR * len(input_vars))(*[v.valueReference for v in input_vars])
        self._in_val = (_C_DOUBLE_ARRAY * len(input_vars))()
        self._out_vr = (_C_VR * len(output_vars))(*[v.valueReference for v in output_vars])
        self._out_val = (_C_DOUBLE_ARRAY * len(output_vars))()
        self._n_in = len(input_vars)
        self._n_out = len(output_vars)
        self._inputs_dirty = False
        self._instantiate()
        self._initialize(
            {param_vars[n].valueReference: float(v) for n, v in (parameters or {}).items()}
            | {start_vars[n].valueReference: float(v) for n, v in (start or {}).items()}
        )

    # ------------------------------------------------------------------ set-up
    def _pick_interface(self, interface: Interface) -> Literal["cs", "me"]:
        a = self.archive
        if interface == "cs" or (interface == "auto" and a.supports_cs):
            if not a.supports_cs:
                raise FmuError([Problem("does not offer Co-Simulation", file=str(a.path))])
            return "cs"
        if not a.supports_me:
            raise FmuError([Problem("does not offer Model Exchange", file=str(a.path))])
        return "me"

    def _logger(self, env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        self._log.append(text)
        del self._log[:-20]

    def _instantiate(self) -> None:
        md = self.archive.model_description
        iface = md.coSimulation if self.kind == "cs" else md.modelExchange
        cls = FMU2Slave if self.kind == "cs" else FMU2Model
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))
        except (ImportError, OSError):  # the proxy only formats messages; run without it
            pass
        try:
            self._fmu = cls(
                guid=md.guid,
                unzipDirectory=str(self.archive.unzipdir),
                modelIdentifier=iface.modelIdentifier,
                instanceName=self.agent,
            )
            self._fmu.instantiate(callbacks=self._callbacks)
        except FMICallException as exc:
            raise self._call_error(exc.function, exc.status) from exc
        except Exception as exc:  # FMPy raises a plain Exception when instantiation returns NULL
            raise SimulationError(
                f"the FMU could not be instantiated: {exc}{self._last_log()}",
                agent=self.agent,
                fmu=self.archive.name,
                time=self.time,
            ) from exc
        dll = self._fmu.dll
        self._component = self._fmu.component
        self._fn = {
            name: getattr(dll, name)
            for name in (
                "fmi2SetupExperiment",
                "fmi2EnterInitializationMode",
                "fmi2ExitInitializationMode",
                "fmi2SetReal",
                "fmi2GetReal",
                "fmi2GetFMUstate",
                "fmi2SetFMUstate",
                "fmi2FreeFMUstate",
                "fmi2Terminate",
            )
        }
        if self.kind == "cs":
            self._fn["fmi2DoStep"] = dll.fmi2DoStep
        else:
            for name in (
                "fmi2NewDiscreteStates",
                "fmi2EnterContinuousTimeMode",
                "fmi2SetTime",
                "fmi2SetContinuousStates",
                "fmi2GetContinuousStates",
                "fmi2GetDerivatives",
                "fmi2CompletedIntegratorStep",
            ):
                self._fn[name] = getattr(dll, name)

    def _initialize(self, values: dict[int, float]) -> None:
        c = self._component
        self._call("fmi2SetupExperiment", c, _FALSE, 0.0, self.time, _FALSE, 0.0)
        if values:
            vr = (_C_VR * len(values))(*values.keys())
            val = (_C_DOUBLE_ARRAY * len(values))(*values.values())
            self._call("fmi2SetReal", c, vr, len(values), val)
        self._call("fmi2EnterInitializationMode", c)
        if self._n_in:
            self._call("fmi2SetReal", c, self._in_vr, self._n_in, self._in_val)
        self._call("fmi2ExitInitializationMode", c)
        if self.kind == "me":
            info = fmi2EventInfo()
            info.newDiscreteStatesNeeded = _TRUE
            while info.newDiscreteStatesNeeded:
                self._call("fmi2NewDiscreteStates", c, ctypes.byref(info))
                if info.terminateSimulation:
                    raise self._sim_error("the FMU asked to terminate during initialization")
            self._call("fmi2EnterContinuousTimeMode", c)
            self._nx = self.archive.model_description.numberOfContinuousStates
            self._x = (_C_DOUBLE_ARRAY * self._nx)()
            self._dx = (_C_DOUBLE_ARRAY * self._nx)()
            self._call("fmi2GetContinuousStates", c, self._x, self._nx)
        self._read_outputs()

    # ------------------------------------------------------------- FMI calls
    def _last_log(self) -> str:
        return f" (FMU log: {self._log[-1]})" if self._log else ""

    def _call_error(self, function: str, status: int) -> FmuCallError:
        return FmuCallError(
            function,
            status,
            agent=self.agent,
            fmu=self.archive.name,
            time=self.time,
            detail=self._log[-1] if self._log else "",
        )

    def _sim_error(self, message: str) -> SimulationError:
        return SimulationError(message, agent=self.agent, fmu=self.archive.name, time=self.time)

    def _call(self, function: str, *args: Any) -> int:
        """The one place where FMI functions are called after instantiation."""
        status: int = self._fn[function](*args)
        if status > 1:  # fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending
            raise self._call_error(function, status)
        return status

    # ------------------------------------------------------------ stepping
    def set_inputs(self, values: Sequence[float]) -> None:
        """Set the inputs (in the order given at construction); applied from now on."""
        buf = self._in_val
        for k in range(self._n_in):
            buf[k] = values[k]
        self._inputs_dirty = True

    def set_input(self, index: int, value: float) -> None:
        self._in_val[index] = value
        self._inputs_dirty = True

    def step_to(self, t: float) -> None:
        """Advance the plant to time ``t`` (never backwards) with the current inputs."""
        h = t - self.time
        if h < -1e-12:
            raise self._sim_error(f"step_to({t}) is before the plant's time {self.time}")
        if self._inputs_dirty:
            self._call("fmi2SetReal", self._component, self._in_vr, self._n_in, self._in_val)
            self._inputs_dirty = False
        if h <= 0.0:
            return
        if self.kind == "cs":
            self._call("fmi2DoStep", self._component, self.time, h, _TRUE)
        else:
            self._me_step(h)
        self.time = t
        self._read_outputs()

    def _me_derivatives(self, t: float, x: Any, out: Any) -> None:
        c = self._component
        self._call("fmi2SetTime", c, t)
        self._call("fmi2SetContinuousStates", c, x, self._nx)
        self._call("fmi2GetDerivatives", c, out, self._nx)

    def _me_step(self, h: float) -> None:
        n = max(1, math.ceil(h / self.me_max_step - 1e-9))
        dt = h / n
        nx = self._nx
        x = np.frombuffer(self._x, dtype=np.float64)
        y = (_C_DOUBLE_ARRAY * nx)()
        yv = np.frombuffer(y, dtype=np.float64)
        dxv = np.frombuffer(self._dx, dtype=np.float64)
        t0 = self.time
        for k in range(n):
            t = t0 + k * dt
            self._me_derivatives(t, self._x, self._dx)
            k1 = dxv.copy()
            yv[:] = x + 0.5 * dt * k1
            self._me_derivatives(t + 0.5 * dt, y, self._dx)
            k2 = dxv.copy()
            yv[:] = x + 0.5 * dt * k2
            self._me_derivatives(t + 0.5 * dt, y, self._dx)
            k3 = dxv.copy()
            yv[:] = x + dt * k3
            self._me_derivatives(t + dt, y, self._dx)
            x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + dxv)
        c = self._component
        self._call("fmi2SetTime", c, t0 + h)
        self._call("fmi2SetContinuousStates", c, self._x, nx)
        enter_event = ctypes.c_int(0)
        terminate = ctypes.c_int(0)
        self._call(
            "fmi2CompletedIntegratorStep", c, _TRUE, ctypes.byref(enter_event), ctypes.byref(terminate)
        )
        if terminate.value:
            raise self._sim_error("the FMU asked to terminate the simulation")

    def _read_outputs(self) -> None:
        self._call("fmi2GetReal", self._component, self._out_vr, self._n_out, self._out_val)
        for k in range(self._n_out):
            if not math.isfinite(self._out_val[k]):
                raise self._sim_error(f"output {self.output_names[k]!r} is {self._out_val[k]} (not finite)")

    @property
    def outputs(self) -> tuple[float, ...]:
        """The outputs at the plant's current time."""
        return tuple(self._out_val)

    def read_into(self, out: Any) -> None:
        """Copy the current outputs into ``out`` (a float array of the right length)."""
        vals = self._out_val
        for k in range(self._n_out):
            out[k] = vals[k]

    def output(self, index: int = 0) -> float:
        return float(self._out_val[index])

    def get_real(self, names: Sequence[str]) -> list[float]:
        """Read any Real variables by name (slow path, for tests and inspection)."""
        vars_ = [self.archive.variable(n, role="read", causalities=_ANY_CAUSALITY) for n in names]
        vr = (_C_VR * len(vars_))(*[v.valueReference for v in vars_])
        val = (_C_DOUBLE_ARRAY * len(vars_))()
        self._call("fmi2GetReal", self._component, vr, len(vars_), val)
        return list(val)

    # --------------------------------------------------------------- state
    def get_state(self) -> Any:
        """Snapshot the FMU state (FMI fmi2GetFMUstate), with the plant time and inputs."""
        state = ctypes.c_void_p()
        self._call("fmi2GetFMUstate", self._component, ctypes.byref(state))
        return (state, self.time, tuple(self._in_val))

    def set_state(self, snapshot: Any) -> None:
        state, time, inputs = snapshot
        self._call("fmi2SetFMUstate", self._component, state)
        self.time = time
        self.set_inputs(inputs)
        if self.kind == "me":
            self._call("fmi2GetContinuousStates", self._component, self._x, self._nx)
        self._read_outputs()

    def free_state(self, snapshot: Any) -> None:
        state = snapshot[0]
        self._call("fmi2FreeFMUstate", self._component, ctypes.byref(state))

    def close(self) -> None:
        """Terminate and free the instance (safe to call twice)."""
        fmu = getattr(self, "_fmu", None)
        if fmu is None:
            return
        self._fmu = None
        try:
            self._fn["fmi2Terminate"](self._component)
        finally:
            fmu.freeInstance()

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_ANY_CAUSALITY = ("input", "output", "local", "parameter", "calculatedParameter", "independent")
