"""The discrete-event kernel: one SimPy environment on an integer time base.

Processes (all created in a fixed order from the scenario, so runs are reproducible):

* one per channel j → i (the leader's included): at each sampling instant the sender
  evaluates its trigger (paper eq. (9)) and transmits; a delivery event reaches the
  receiver after the channel's latency, unless the channel drops it;
* one per follower self channel i → i: the same rule on i's own last broadcast;
* one per follower sensor channel when PETM-B is on (paper Section V);
* one per follower controller, every ``control_period``: it reads the plant output,
  computes U_i(t) and hands it to the actuator delay line; the release, D_i later, is
  a PLANT-phase event that first advances the plant FMU to that instant;
* one recorder, every ``record_interval``.

Plant FMUs are advanced lazily, exactly to each instant where their output is read
or their input changes, never past it. Simultaneous events run in the order of
:class:`~corpet_cosim.kernel.timebase.Phase`: sample → deliver → control → plant → record.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import simpy
from numpy.typing import NDArray
from simpy.events import Event, EventPriority

from corpet_cosim.agents.controller import PredictorController
from corpet_cosim.agents.filter import EventTriggeredFilter
from corpet_cosim.agents.kernels import expm_apply, spectral_norm
from corpet_cosim.agents.model import ControllerModel
from corpet_cosim.agents.observer import Broadcast, DistributedObserver
from corpet_cosim.errors import CorpetError, FmuError, ScenarioError, SimulationError
from corpet_cosim.fmu.archive import open_fmu
from corpet_cosim.fmu.plant import Plant
from corpet_cosim.kernel.timebase import Phase, TimeBase
from corpet_cosim.network.channel import (
    DELIVERED,
    DROPPED,
    KIND_OBSERVER,
    KIND_SELF,
    KIND_SENSOR,
    ChannelStats,
    EventLog,
    Impairments,
    LinkModel,
)
from corpet_cosim.network.delayline import DelayLine
from corpet_cosim.network.trigger import ObserverTrigger, PeriodicTrigger, PetmTrigger, SensorTrigger
from corpet_cosim.scenario import expressions
from corpet_cosim.scenario.loader import LEADER, LoadedScenario

Array = NDArray[np.float64]
Sink = Callable[[list[str]], None]
#: |e_i| band for the settling time in the report.
_SETTLE_BAND = 0.02


class _InterruptFlag:
    """Set from a signal handler; checked by the running simulation at every control
    instant, so that a run stops between events, never inside compiled or FMU code."""

    requested = False


def request_interrupt() -> None:
    _InterruptFlag.requested = True


def clear_interrupt() -> None:
    _InterruptFlag.requested = False


class PhasedTimeout(Event):
    """A timeout that fires in a given phase (SimPy priority) of its instant."""

    #: events created so far (for the progress display)
    count = 0

    def __init__(self, env: simpy.Environment, delay: int, phase: Phase) -> None:
        PhasedTimeout.count += 1
        self.env = env
        self.callbacks: list[Any] = []
        self._value = None
        self._ok = True
        env.schedule(self, EventPriority(int(phase)), delay)


@dataclass
class Metrics:
    """Regulation-error accumulators of one follower, updated at every control instant."""

    tail_start: float
    max_abs_error: float = 0.0
    tail_max_abs_error: float = 0.0
    iae: float = 0.0
    last_error: float = math.nan
    settle_candidate: float | None = 0.0
    observer_tail_v: float = 0.0
    observer_tail_S: float = 0.0
    samples: int = 0

    def add(self, t: float, error: float, dt: float, settle_band: float) -> None:
        """One control instant's error (finite: outputs are checked when read)."""
        a = abs(error)
        self.max_abs_error = max(self.max_abs_error, a)
        if t >= self.tail_start and a > self.tail_max_abs_error:
            self.tail_max_abs_error = a
        self.iae += a * dt
        if a > settle_band:
            self.settle_candidate = None
        elif self.settle_candidate is None:
            self.settle_candidate = t
        self.last_error = error
        self.samples += 1


@dataclass
class Follower:
    name: str
    n: int
    observer: DistributedObserver
    controller: PredictorController
    plant: Plant
    delay_ticks: int
    delay_line: DelayLine
    disturbance: Callable[[float], float] | None
    filter: EventTriggeredFilter | None
    metrics: Metrics
    aligned: bool = False  # D_i is a multiple of the control period
    sensor_ref: float | None = None
    u_applied: float = 0.0
    x: Array = field(default_factory=lambda: np.zeros(1))


@dataclass
class Channel:
    stats: ChannelStats
    sender: str
    receiver: str
    period_ticks: int
    phase_ticks: int
    link: LinkModel
    weight: float
    ref: Broadcast | None = None
    #: the sender's extrapolation v̄(τ, t̄) of ``ref`` at the latest sampling instant τ
    ref_value: Array = field(default_factory=lambda: np.zeros(0))


class Simulation:
    """A scenario wired into SimPy processes. ``run()`` advances it to the stop time."""

    def __init__(
        self,
        loaded: LoadedScenario,
        *,
        stop: float | None = None,
        events: EventLog | None = None,
        signals: Sink | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        self.loaded = loaded
        sc = loaded.scenario
        self.sc = sc
        self.stop = float(stop if stop is not None else sc.time.stop)
        self.tb = TimeBase(sc.time.tick)
        self.stop_ticks = self.tb.ticks(self.stop)
        self.env = simpy.Environment()
        self.events = events if events is not None else EventLog()
        self._signals = signals
        self._progress = progress
        self.S = np.array(sc.leader.S, dtype=float)
        self.v0 = np.array(sc.leader.v0, dtype=float)
        self.F = np.array(sc.leader.output_row, dtype=float)
        self.nv = len(self.v0)
        self.ack = sc.network.ack
        self._leader_cache: tuple[int, Array] = (-1, self.v0)
        self.followers: dict[str, Follower] = {}
        self.channels: list[Channel] = []
        self.self_stats: dict[str, ChannelStats] = {}
        self.sensor_stats: dict[str, ChannelStats] = {}
        self.time = 0.0
        self.complete = False
        try:
            self._build()
        except BaseException:
            self.close()  # free the plant instances made before the failure
            raise

    # ------------------------------------------------------------------ build
    def _periodic_count(self, period: float, phase: float) -> int:
        return len(self.tb.instants(period, phase, self.stop))

    def _impairments(self, item: Any) -> Impairments:
        net = self.sc.network
        return Impairments(
            latency=net.latency if item.latency is None else item.latency,
            jitter=net.jitter if item.jitter is None else item.jitter,
            loss=net.loss if item.loss is None else item.loss,
        )

    def _build(self) -> None:
        sc = self.sc
        obs_cfg = sc.observer
        trig = obs_cfg.trigger
        self.trigger: ObserverTrigger = (
            PetmTrigger(trig.delta_S, trig.delta_v, trig.gamma_S, trig.gamma_v)
            if trig.policy == "petm"
            else PeriodicTrigger()
        )
        neighbours: dict[str, dict[str, float]] = {name: {} for name in sc.agent_names}
        for k, edge in enumerate(sc.network.edges):
            neighbours[edge.to][edge.sender] = edge.weight
            stats = ChannelStats(
                KIND_OBSERVER,
                edge.sender,
                edge.to,
                edge.period,
                self._periodic_count(edge.period, edge.phase),
            )
            self.channels.append(
                Channel(
                    stats,
                    edge.sender,
                    edge.to,
                    self.tb.ticks(edge.period),
                    self.tb.ticks(edge.phase),
                    LinkModel(self._impairments(edge), sc.network.seed, k),
                    edge.weight,
                )
            )
        for name, cfg in sc.followers.agents.items():
            self.followers[name] = self._make_follower(name, cfg, neighbours[name])
        # one process per sampling clock (period, phase); a clock samples its channels in
        # a fixed order: network channels in edge order, then self, then sensor channels
        clocks: dict[tuple[int, int], list[Callable[[int], None]]] = {}
        for ch in self.channels:
            clocks.setdefault((ch.period_ticks, ch.phase_ticks), []).append(partial(self._sample_channel, ch))
        for name in sc.agent_names:
            period, phase = self._self_period(name)
            key = (self.tb.ticks(period), self.tb.ticks(phase))
            clocks.setdefault(key, []).append(self._self_sampler(name, period))
        if sc.sensor.enabled:
            key = (self.tb.ticks(sc.sensor.period), self.tb.ticks(sc.sensor.phase))
            for name in sc.agent_names:
                clocks.setdefault(key, []).append(self._sensor_sampler(name))
        env = self.env
        for (period_ticks, phase_ticks), samplers in clocks.items():
            env.process(self._clock_process(period_ticks, phase_ticks, samplers))
        env.process(self._control_process(sc.agent_names))
        env.process(self._record_process())

    def _self_period(self, name: str) -> tuple[float, float]:
        net = self.sc.network
        if name in net.self_periods:
            period = net.self_periods[name]
        else:  # default: the fastest incoming channel
            period = min(e.period for e in net.edges if e.to == name)
        return period, net.self_phases.get(name, 0.0)

    def _make_follower(self, name: str, cfg: Any, neighbours: dict[str, float]) -> Follower:
        sc = self.sc
        n = len(cfg.plant.outputs)
        model = ControllerModel(cfg.models, n, sc.controller.scheme)
        observer = DistributedObserver(
            self.nv, sc.observer.kappa1, sc.observer.kappa2, neighbours, max_step=sc.observer.max_step
        )
        controller = PredictorController(
            model,
            np.array(cfg.gains, dtype=float),
            cfg.D_hat,
            sc.time.control_period,
            self.F,
            predictor=sc.controller.predictor,
        )
        inputs = [cfg.plant.input]
        if cfg.disturbance is not None:
            inputs.append(cfg.plant.disturbance_input)
        loc = ("followers", "agents", name, "plant", "fmu")
        try:
            archive = open_fmu(self.loaded.resolve(cfg.plant.fmu))
            plant = Plant(
                archive,
                agent=name,
                inputs=inputs,
                outputs=cfg.plant.outputs,
                parameters=cfg.plant.parameters,
                start=cfg.plant.start,
                interface=cfg.plant.interface,
            )
        except FmuError as exc:
            problems = [self.loaded.problem(loc, str(p), hint=None) for p in exc.problems]
            raise ScenarioError(problems) from exc
        disturbance = None
        if cfg.disturbance is not None:
            disturbance = expressions.parse(cfg.disturbance, ("t",)).func
        period, phase = self._self_period(name)
        self.self_stats[name] = ChannelStats(
            KIND_SELF, name, name, period, self._periodic_count(period, phase)
        )
        filt = None
        if sc.sensor.enabled:
            filt = EventTriggeredFilter(model, sc.sensor.L, self.F)
            s = sc.sensor
            self.sensor_stats[name] = ChannelStats(
                KIND_SENSOR, name, name, s.period, self._periodic_count(s.period, s.phase)
            )
        delay_ticks = self.tb.ticks(cfg.delay)
        aligned = delay_ticks % self.tb.ticks(sc.time.control_period) == 0
        return Follower(
            name=name,
            n=n,
            observer=observer,
            controller=controller,
            plant=plant,
            delay_ticks=delay_ticks,
            delay_line=DelayLine(delay_ticks),
            aligned=aligned,
            disturbance=disturbance,
            filter=filt,
            metrics=Metrics(tail_start=self.stop / 2),
            x=np.array(plant.outputs, dtype=float),
        )

    # ------------------------------------------------------------- helpers
    def leader_state(self, tick: int) -> Array:
        """v(t) = expm(S t) v0 (exact), cached for the current instant."""
        cached_tick, value = self._leader_cache
        if cached_tick != tick:
            value = expm_apply(self.S * self.tb.seconds(tick), self.v0)
            self._leader_cache = (tick, value)
        return value

    def _sender_state(self, sender: str, tick: int) -> tuple[Array, Array]:
        """(Ŝ_j(τ), v̂_j(τ)) of a sender at a sampling instant (S and v(τ) for the leader)."""
        if sender == LEADER:
            return self.S, self.leader_state(tick)
        obs = self.followers[sender].observer
        obs.advance_to(self.tb.seconds(tick))
        return obs.S_hat, obs.v_hat

    def _at(self, tick: int, phase: Phase) -> PhasedTimeout:
        return PhasedTimeout(self.env, tick - int(self.env.now), phase)

    def _read_plant(self, f: Follower, t: float) -> Array:
        """Advance the plant to t and return its outputs (in a buffer reused per follower)."""
        f.plant.step_to(t)
        f.plant.read_into(f.x)
        return f.x

    # ----------------------------------------------------------- processes
    def _clock_process(
        self, period_ticks: int, phase_ticks: int, samplers: list[Callable[[int], None]]
    ) -> Generator[Event, Any, None]:
        """A sampling clock: at phase + k·period, each of its channels samples in turn."""
        for tick in range(phase_ticks, self.stop_ticks, period_ticks):
            yield self._at(tick, Phase.SAMPLE)
            for sample in samplers:
                sample(tick)

    def _sample_channel(self, ch: Channel, tick: int) -> None:
        """A sampling instant of channel j → i: the sender evaluates paper eq. (9)."""
        t = self.tb.seconds(tick)
        S_now, v_now = self._sender_state(ch.sender, tick)
        ref = ch.ref
        if ref is None:
            fires = True
        else:
            # v̄(τ, t̄) advanced by one sampling period with the cached exact propagator
            ch.ref_value = ref.propagator(ch.stats.period) @ ch.ref_value
            fires = self.trigger.fires(t, S_now, ref.S_hat, v_now, ch.ref_value)
        if not fires:
            return
        msg = Broadcast(S_now.copy(), v_now.copy(), t)
        arrival = self._transmit(ch.link, ch.stats, KIND_OBSERVER, ch.sender, ch.receiver, tick)
        if arrival is not None or not self.ack:
            ch.ref = msg
            ch.ref_value = msg.v_hat.copy()
        if arrival is not None and arrival < self.stop_ticks:
            receiver = self.followers[ch.receiver].observer
            sender = ch.sender

            def deliver(_: Event) -> None:
                receiver.advance_to(self.tb.seconds(arrival))
                receiver.receive(sender, msg)

            self._at(arrival, Phase.DELIVER).callbacks.append(deliver)

    def _transmit(
        self, link: LinkModel, stats: ChannelStats, kind: str, sender: str, receiver: str, tick: int
    ) -> int | None:
        """One transmission: draw its fate, count and log it; the arrival tick, or None if dropped."""
        t = self.tb.seconds(tick)
        delivered, latency = link.draw()
        stats.record(t, delivered)
        self.events.write(t, kind, sender, receiver, DELIVERED if delivered else DROPPED)
        return tick + self.tb.ticks(latency) if delivered else None

    def _self_sampler(self, name: str, period: float) -> Callable[[int], None]:
        """The self channel i → i: i's own last broadcast, triggered by the same rule."""
        obs = self.followers[name].observer
        stats = self.self_stats[name]
        first = [True]
        ref_value = [obs.v_hat.copy()]  # v̄_i(τ, t̄^ii) at the latest sampling instant

        def sample(tick: int) -> None:
            t = self.tb.seconds(tick)
            obs.advance_to(t)
            ref = obs.self_broadcast
            if not first[0]:  # advanced by one period with the exact propagator
                ref_value[0] = ref.propagator(period) @ ref_value[0]
            if first[0] or self.trigger.fires(t, obs.S_hat, ref.S_hat, obs.v_hat, ref_value[0]):
                obs.set_self_broadcast(obs.broadcast())
                ref_value[0] = obs.v_hat.copy()
                stats.record(t, True)
                self.events.write(t, KIND_SELF, name, name, DELIVERED)
            first[0] = False

        return sample

    def _sensor_sampler(self, name: str) -> Callable[[int], None]:
        """The sensor channel of PETM-B (paper Section V-A)."""
        f = self.followers[name]
        s = self.sc.sensor
        trig = SensorTrigger(s.delta_phi, s.gamma_phi, always=s.policy == "periodic")
        link = LinkModel(
            self._impairments(s), self.sc.network.seed, 10_000 + len(self.channels) + self._index(name)
        )
        stats = self.sensor_stats[name]
        assert f.filter is not None
        filt = f.filter

        def sample(tick: int) -> None:
            t = self.tb.seconds(tick)
            y = self._read_plant(f, t)[0]
            f.observer.advance_to(t)
            phi = float(y - self.F @ f.observer.self_extrapolation(t))  # φ_i = Y_i − F v̄_i(t, t̄^ii)
            filt.sample()
            if not trig.fires(t, phi, f.sensor_ref):
                return
            arrival = self._transmit(link, stats, KIND_SENSOR, name, name, tick)
            if arrival is not None or not self.ack:
                f.sensor_ref = phi
            if arrival is not None and arrival < self.stop_ticks:
                self._at(arrival, Phase.DELIVER).callbacks.append(lambda _e, value=phi: filt.deliver(value))

        return sample

    def _index(self, name: str) -> int:
        return self.sc.agent_names.index(name)

    def _control_process(self, names: list[str]) -> Generator[Event, Any, None]:
        """The controllers' common clock: every ``control_period``, each follower in
        scenario order reads its plant, updates its observer and computes U_i(t). One
        process for all of them (they sample at the same instants) saves N − 1 events
        per instant; the order within the CONTROL phase is the same as with one each."""
        followers = [self.followers[n] for n in names]
        limits = [self.sc.followers.agents[n].divergence_limit for n in names]
        period = self.tb.ticks(self.sc.time.control_period)
        for tick in range(0, self.stop_ticks, period):
            yield self._at(tick, Phase.CONTROL)
            if _InterruptFlag.requested:
                raise KeyboardInterrupt
            t = self.tb.seconds(tick)
            y0 = float(self.F @ self.leader_state(tick))
            for f, limit in zip(followers, limits, strict=True):
                self._control_step(f, tick, t, y0, period, limit)
            self.time = t

    def _control_step(self, f: Follower, tick: int, t: float, y0: float, period: int, limit: float) -> None:
        obs = f.observer
        ctrl = f.controller
        filt = f.filter
        obs.advance_to(t)
        x = self._read_plant(f, t)
        y = x[0]
        if abs(y) > limit:
            raise SimulationError(
                f"the output diverged: |y| = {abs(y):.3g} exceeds divergence_limit = {limit:g}",
                agent=f.name,
                fmu=f.plant.archive.name,
                time=t,
            )
        if filt is not None:
            # PETM-B: the controller sees the filter's X̂_i instead of X_i − F v̂_i
            if tick > 0:
                filt.step(self.sc.time.control_period, obs.v_hat, obs.S_hat, ctrl.delayed_input())
            x_est = np.array([filt.x_hat + float(self.F @ obs.v_hat)])
        else:
            x_est = x
        U = ctrl.update(x_est, obs.S_hat, obs.v_hat)
        if not math.isfinite(U):
            raise SimulationError("the control input is not finite", agent=f.name, time=t)
        self._schedule_release(f, tick, U, period)
        if f.disturbance is not None:
            f.plant.set_input(1, f.disturbance(t))
        f.metrics.add(t, float(y) - y0, self.sc.time.control_period, _SETTLE_BAND)

    def _schedule_release(self, f: Follower, tick: int, U: float, period: int) -> None:
        """Queue U for release D_i later. When D_i is a multiple of the control period the
        release falls on a control instant: it is applied at the end of that instant's
        control event, which is the same as a PLANT-phase event since nothing else reads
        or changes this plant in between; otherwise it gets a PLANT-phase event of its own."""
        release = f.delay_line.push(tick, U)
        if f.aligned:
            if tick >= f.delay_ticks:
                f.u_applied = f.delay_line.release(tick)
                f.plant.set_input(0, f.u_applied)
            return
        if release >= self.stop_ticks:
            return
        ev = self._at(release, Phase.PLANT)
        plant = f.plant
        line = f.delay_line

        def apply(_: Event) -> None:
            plant.step_to(self.tb.seconds(release))
            f.u_applied = line.release(release)
            plant.set_input(0, f.u_applied)

        ev.callbacks.append(apply)

    def _record_process(self) -> Generator[Event, Any, None]:
        interval = self.tb.ticks(self.sc.time.record_interval)
        for tick in range(0, self.stop_ticks + 1, interval):
            yield self._at(tick, Phase.RECORD)  # the last row is at the stop time itself
            self._record(tick)
            if self._progress is not None:
                self._progress(self.tb.seconds(tick))

    def signal_header(self) -> list[str]:
        cols = ["t"] + [f"v{k + 1}" for k in range(self.nv)] + ["y0"]
        for name, f in self.followers.items():
            cols += [f"y_{name}", f"e_{name}", f"U_{name}", f"u_applied_{name}"]
            cols += [f"x{k + 1}_{name}" for k in range(1, f.n)]
            cols += [f"vhat{k + 1}_{name}" for k in range(self.nv)]
            cols += [f"Shat{r + 1}{c + 1}_{name}" for r in range(self.nv) for c in range(self.nv)]
            if f.filter is not None:
                cols.append(f"xhat_{name}")
        return cols

    def _record(self, tick: int) -> None:
        t = self.tb.seconds(tick)
        v = self.leader_state(tick)
        y0 = float(self.F @ v)
        row = [f"{t:.6f}"] + [f"{x:.9g}" for x in v] + [f"{y0:.9g}"]
        for f in self.followers.values():
            f.observer.advance_to(t)
            x = self._read_plant(f, t)
            e = float(x[0]) - y0
            row += [f"{x[0]:.9g}", f"{e:.9g}", f"{f.controller.last_output:.9g}", f"{f.u_applied:.9g}"]
            row += [f"{xk:.9g}" for xk in x[1:]]
            row += [f"{val:.9g}" for val in f.observer.v_hat]
            row += [f"{val:.9g}" for val in f.observer.S_hat.ravel()]
            if f.filter is not None:
                row.append(f"{f.filter.x_hat:.9g}")
            if t >= f.metrics.tail_start:
                m = f.metrics
                dv = f.observer.v_hat - v
                m.observer_tail_v = max(m.observer_tail_v, math.sqrt(float(dv @ dv)))
                m.observer_tail_S = max(m.observer_tail_S, spectral_norm(f.observer.S_hat - self.S))
        if self._signals is not None:
            self._signals(row)

    # ----------------------------------------------------------------- run
    def run(self) -> None:
        """Run to the stop time. On failure the state up to the failure stays readable."""
        try:
            self.env.run(until=self.stop_ticks + 1)
        except CorpetError as exc:
            # SimPy re-raises a process's exception as a copy made from its args, with the
            # original as __cause__: raise the original, which knows agent, FMU and time
            cause = exc.__cause__
            raise (cause if isinstance(cause, CorpetError) else exc) from None
        self.complete = True

    def close(self) -> None:
        for f in self.followers.values():
            f.plant.close()
