"""The discrete-event engine: one SimPy environment on an integer time base.

Processes (all created in a fixed order from the scenario, so runs are reproducible):

* one for the sampling clocks (period, phase): at each instant, each clock due there
  samples its channels in turn (network channels in edge order, then self channels, then
  sensor channels; clocks that share an instant share its event; with local node clocks,
  one process per clock) —
  the sender evaluates its trigger rule (paper eq. (9)) and maybe transmits; the link
  decides the delivery (:mod:`corpet_cosim.network.link`);
* one for the controllers, every ``control_period``: each follower reads its plant
  output, updates its observer and computes U_i(t), which its actuator delay line
  releases D_i later (a PLANT-phase event that first advances the plant FMU);
* one recorder, every ``record_interval`` (none when nothing records or shows progress).

Plant FMUs are advanced lazily, exactly to each instant where their output is read or
their input changes, never past it. Simultaneous events run in the order of
:class:`~corpet_cosim.engine.timebase.Phase`: sample → deliver → control → plant → record.
Metrics are taken at the control instants (:mod:`corpet_cosim.engine.metrics`); rows go
to a recorder (:mod:`corpet_cosim.engine.recorder`), which alone formats them.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Generator
from functools import partial
from typing import Any

import numpy as np
import simpy
from numpy.typing import NDArray
from simpy.events import Event

from corpet_cosim.agents import warm
from corpet_cosim.agents.kernels import estimate_errors, expm_apply
from corpet_cosim.agents.laws import BUILT_IN_LAW, law_error, law_output
from corpet_cosim.engine import build, compiled_control, structures
from corpet_cosim.engine.build import Follower
from corpet_cosim.engine.compiled_control import CompiledGroup
from corpet_cosim.engine.paper_channels import ObserverChannel, SensorChannel
from corpet_cosim.engine.recorder import FrameLog, Recorder
from corpet_cosim.engine.sampling import ClockBatch
from corpet_cosim.engine.timebase import Phase, Scheduler, TimeBase
from corpet_cosim.errors import CorpetError, Problem, ScenarioError, SimulationClosedError
from corpet_cosim.network import media
from corpet_cosim.network.channel import (
    KIND_OBSERVER,
    KIND_SELF,
    KIND_SENSOR,
    Channel,
    ChannelStats,
    TransmissionLog,
)
from corpet_cosim.network.clock import LocalClock
from corpet_cosim.network.media.base import SharedMedium
from corpet_cosim.network.media.can import CanBus
from corpet_cosim.network.trigger import make_trigger, rule_label
from corpet_cosim.nodes import NodeRuntime, attach_traffic, build_nodes, schedule_window
from corpet_cosim.scenario.loader import LEADER, LoadedScenario

Array = NDArray[np.float64]


class Interrupt:
    """A stop request for one simulation (set from a signal handler): checked at every
    control instant, so a run stops between events, never inside compiled or FMU code."""

    def __init__(self) -> None:
        self.requested = False

    def request(self) -> None:
        self.requested = True


class Simulation:
    """A scenario wired into SimPy processes.

    ``run()`` advances to the stop time; ``run(until=t)`` to every event at instants ≤ t,
    and a later ``run`` goes on from there. ``followers``, ``channels`` and ``time`` may be
    inspected in between. ``finish()`` ends the recording (transmissions still in flight
    are logged as such); ``close()`` frees the plant FMUs.
    """

    def __init__(
        self,
        loaded: LoadedScenario,
        *,
        stop: float | None = None,
        recorder: Recorder | None = None,
        progress: Callable[[float], None] | None = None,
        interrupt: Interrupt | None = None,
        plants: build.PlantFactory = build.fmu_plant,
        compiled_control: bool = True,
        loop_plants: Any = None,
    ) -> None:
        warm.start_helper()  # with a cold JIT cache: kernels compiled beside this process
        self.loaded = loaded
        #: run control groups that allow it compiled (``engine/compiled_control.py``)
        self.compiled_control = compiled_control
        #: per follower: "compiled" or why its control instants run in Python
        self.control_paths: dict[str, str] = {}
        self._plants = plants
        sc = loaded.scenario
        self.sc = sc
        self.stop = float(stop if stop is not None else sc.time.stop)
        self.tb = TimeBase(sc.time.tick)
        self.stop_ticks = self.tb.ticks(self.stop)
        self.env = simpy.Environment()
        self.scheduler = Scheduler(self.env, self.tb, self.stop_ticks)
        self.recorder = recorder
        self.interrupt = interrupt if interrupt is not None else Interrupt()
        self._progress = progress
        self.log = TransmissionLog(recorder.event if recorder is not None else None)
        leader = sc.leader
        self.S = np.array(leader.S if leader is not None else np.zeros((0, 0)), dtype=float)
        self.v0 = np.array(leader.v0 if leader is not None else [], dtype=float)
        self.F = np.array(leader.output_row if leader is not None else [], dtype=float)
        self.nv = len(self.v0)
        self._loop_plants = loop_plants
        #: the structures beyond the paper's (loops, agents: engine/structures.py), in build order
        self.structures: list[Any] = []
        self._leader_cache: tuple[int, Array] = (-1, self.v0)
        self._compiled: CompiledGroup | None = None  # the true-time control group, when compiled
        self._record_ticks = self.tb.ticks(self.sc.time.record_interval)
        self._record_next = 0  # the next record instant (tick)
        self.followers: dict[str, Follower] = {}
        #: network channels j → i in edge order
        self.channels: list[ObserverChannel] = []
        self.self_channels: dict[str, ObserverChannel] = {}
        self.sensor_channels: dict[str, SensorChannel] = {}
        #: the shared medium (None: the ideal network) and the nodes' local clocks
        self.medium: SharedMedium | None = None
        self.clocks: dict[str, LocalClock] = {}
        #: the computing nodes (``nodes``, docs/nodes.md)
        self.nodes: dict[str, NodeRuntime] = {}
        self.time = 0.0
        self.complete = False
        self.finished = False
        #: the plant FMUs are freed (``close``): the simulation can no longer run
        self.closed = False
        self._until_ticks = -1  # the last instant ``run`` went through (tick)
        #: the kernel's events have run for every tick before this one (on a failure or an
        #: interruption: before and at the instant it happened)
        self._reached_ticks = 0
        try:
            self._build()
        except BaseException:
            self.close()  # free the plant instances made before the failure
            raise
        if recorder is not None:
            recorder.start(self.signal_header(), self.tb.seconds)

    # ------------------------------------------------------------------ build
    def _channel_args(self, period: float, phase: float, kind: str, params: Any) -> dict[str, Any]:
        return {
            "period_ticks": self.tb.ticks(period),
            "phase_ticks": self.tb.ticks(phase),
            "trigger": make_trigger(params, KIND_SENSOR if kind == KIND_SENSOR else KIND_OBSERVER),
            "rule": rule_label(params),
            "log": self.log,
            "seconds": self.tb.seconds,
            "ack": self.sc.network.ack,
            "float32": self.sc.network.medium.encoding == "float32",
        }

    def _build(self) -> None:
        sc = self.sc
        neighbours: dict[str, dict[str, float]] = {name: {} for name in sc.agent_names}
        for edge in sc.network.edges:
            neighbours[edge.to][edge.sender] = edge.weight
        self.clocks = {
            n: LocalClock(n, c.offset, c.drift_ppm, self.tb.tick) for n, c in sc.network.clocks.items()
        }
        for name in sc.agent_names:
            self.followers[name] = build.make_follower(
                self.loaded, name, neighbours[name], self.tb, self.stop, self._plants
            )
            if name in self.clocks:  # its control instants are not a fixed number of ticks apart
                self.followers[name].aligned = False
        self.medium = media.build_medium(sc, self.scheduler, self.tb.tick, self.stop_ticks)
        self._record_frames()
        window = schedule_window(sc)
        if window is not None and self.medium is not None:  # which frame is on the medium when
            self.medium.trace = []
            self.medium.trace_window = (self.tb.ticks(window[0]), self.tb.ticks(window[1]))
        if sc.followers is not None:
            self._build_paper_channels()
        self.nodes = build_nodes(sc, self.scheduler, self.clocks)  # before the loops: their controllers' CPUs
        structures.build_all(self, self._loop_plants)  # appended to self.structures as built
        attach_traffic(self.nodes, sc, self.medium, self.scheduler)  # after every channel's port
        self._start_processes()
        for node in self.nodes.values():
            node.start()

    def _build_paper_channels(self) -> None:
        """The observer network's channels j → i, the self channels, the sensor channels."""
        sc = self.sc
        trigger = sc.observer.trigger
        payload = media.observer_values(self.nv)  # Ŝ, v̂, t̄
        nbytes = media.message_bytes(sc, payload)
        for k, edge in enumerate(sc.network.edges):
            stats = ChannelStats(KIND_OBSERVER, edge.sender, edge.to, edge.period)
            self.channels.append(
                ObserverChannel(
                    stats,
                    source=partial(self._sender_state, edge.sender),
                    receiver=self.followers[edge.to].observer,
                    link=build.edge_link(sc, k, self.scheduler, self.medium),
                    nbytes=nbytes,
                    **self._channel_args(edge.period, edge.phase, KIND_OBSERVER, trigger),
                )
            )
        for name in sc.agent_names:
            period, phase = build.self_period(sc, name)
            self.self_channels[name] = ObserverChannel(
                ChannelStats(KIND_SELF, name, name, period),
                source=partial(self._sender_state, name),
                receiver=self.followers[name].observer,
                link=None,
                nbytes=nbytes,
                **self._channel_args(period, phase, KIND_SELF, trigger),
            )
        if sc.sensor.enabled:
            s = sc.sensor
            for k, name in enumerate(sc.agent_names):
                filt = self.followers[name].filter
                assert filt is not None
                self.sensor_channels[name] = SensorChannel(
                    ChannelStats(KIND_SENSOR, name, name, s.period),
                    source=partial(self._sensor_reading, self.followers[name]),
                    deliver=filt.deliver,
                    link=build.sensor_link(sc, k, self.scheduler, self.medium),
                    nbytes=media.message_bytes(sc, 1),
                    **self._channel_args(s.period, s.phase, KIND_SENSOR, s.rule),
                )

    def _record_frames(self) -> None:
        """On a CAN bus, a recorder with ``frame`` is told of every frame (frames.csv)."""
        sink = getattr(self.recorder, "frame", None)
        if not isinstance(self.medium, CanBus) or sink is None:
            return
        rows = getattr(self.recorder, "frame_rows", None)
        encoding = self.sc.network.medium.encoding
        self.medium.on_frame = FrameLog(sink, self.tb.seconds, encoding, self.tb.tick, rows)

    def _start_processes(self) -> None:
        """One process for all sampling clocks on true time (one per clock (node clock,
        period, phase) when local clocks exist), each clock's channels in a fixed order;
        one control process per node clock (all followers on true time share one, as do
        followers whose clocks are alike); the recorder (if anything records). Without
        clocks this is one sampling process and one control process."""
        for ch in self.all_channels():
            receiver_clock = self.clocks.get(ch.receiver)
            if receiver_clock is not None:
                ch.restamp = partial(self._restamp, receiver_clock)
        clocks: dict[tuple[Any, int, int], list[Channel]] = {}
        for ch in self.all_channels():
            clocks.setdefault((self._clock_key(ch.sender), ch.period_ticks, ch.phase_ticks), []).append(ch)
        env = self.env
        if all(key is None for key, _, _ in clocks):
            # true time only: the sampling clocks share one process and one event per instant
            env.process(self._sampling_process([(p, ph, chs) for (_, p, ph), chs in clocks.items()]))
        else:
            for (key, period_ticks, phase_ticks), channels in clocks.items():
                clock = self.clocks[channels[0].sender] if key is not None else None
                env.process(self._clock_process(period_ticks, phase_ticks, channels, clock))
        groups: dict[Any, list[str]] = {}
        for name in self.sc.agent_names:
            groups.setdefault(self._clock_key(name), []).append(name)
        for key, names in groups.items():
            clock = self.clocks[names[0]] if key is not None else None
            group = self._compiled_group(names)
            if group is not None:
                self._compiled = group
            env.process(self._control_process(names, clock, group))
        if self.recorder is not None or self._progress is not None:  # else its events carry nothing
            env.process(self._record_process())
            group = self._compiled
            if group is not None and group.two_pass and self._record_ticks % group.period == 0:
                group.records = True  # its calls keep the rows of the record instants they run

    def _clock_key(self, node: str) -> tuple[float, float] | None:
        """Nodes whose clocks are alike act at the same instants (None: true time)."""
        clock = self.clocks.get(node)
        return None if clock is None else (clock.offset, clock.drift_ppm)

    def _restamp(self, clock: LocalClock, stamp: float, tick: int) -> float:
        """A sender's stamp as the receiver (on ``clock``) reads it, in the true-time frame
        its observer integrates in: t̄ − (local − true) at the delivery."""
        return stamp - clock.error(self.tb.seconds(tick))

    def all_channels(self) -> list[Channel]:
        """The sampled channels: network channels in edge order, then self channels, then
        sensor channels, then the structures' (loops, agents) in build order."""
        paper = [*self.channels, *self.self_channels.values(), *self.sensor_channels.values()]
        return paper + [ch for st in self.structures for ch in st.channels()]

    def structure_channels(self) -> list[Channel]:
        """Every channel of the structures (loops, agents), sampled or sent."""
        return [ch for st in self.structures for ch in st.all_channels()]

    # ------------------------------------------------------------- sources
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

    def _sensor_reading(self, f: Follower, tick: int) -> float:
        """φ_i(τ_p) = Y_i(τ_p) − F v̄_i(τ_p, t̄^ii) (paper Section V-A); the filter holds its sample."""
        t = self.tb.seconds(tick)
        y = self._read_plant(f, t)[0]
        f.observer.advance_to(t)
        phi = float(y - self.F @ f.observer.self_extrapolation(t))
        assert f.filter is not None
        f.filter.sample()
        return phi

    def _read_plant(self, f: Follower, t: float) -> Array:
        """Advance the plant to t and return its outputs (in a buffer reused per follower)."""
        f.plant.step_to(t)
        f.plant.read_into(f.x)
        return f.x

    # ----------------------------------------------------------- processes
    def _sampling_process(self, clocks: list[tuple[int, int, list[Channel]]]) -> Generator[Event, Any, None]:
        """All true-time sampling clocks (period, phase, channels) in one process: one event
        per instant at which any of them samples. Within an instant the clocks sample in the
        order their own events would have run — the order in which each scheduled its next
        instant (SimPy runs simultaneous events of one phase in scheduling order), which is
        the order of ``clocks`` at the first instant."""
        at = self.scheduler.at
        stop = self.stop_ticks
        heap = [(phase, k, k) for k, (_, phase, _) in enumerate(clocks) if phase < stop]
        heapq.heapify(heap)
        seq = len(clocks)
        # built when the process starts, after the control groups (engine/sampling.py)
        batches = [ClockBatch(self, channels) for _, _, channels in clocks]
        structures_only = not self.followers  # no control process keeps the time: this one does
        while heap:
            tick = heap[0][0]
            yield at(tick, Phase.SAMPLE)
            if structures_only:
                self.time = self.tb.seconds(tick)
            while heap and heap[0][0] == tick:
                k = heapq.heappop(heap)[2]
                period = clocks[k][0]
                batches[k].sample(tick)
                if tick + period < stop:
                    heapq.heappush(heap, (tick + period, seq, k))
                    seq += 1

    def _clock_process(
        self, period_ticks: int, phase_ticks: int, channels: list[Channel], clock: LocalClock | None = None
    ) -> Generator[Event, Any, None]:
        """A sampling clock: at phase + k·period, each of its channels samples in turn (on a
        node's local clock: at the true ticks of its local instants, stamped locally)."""
        at = self.scheduler.at
        if clock is None:
            for tick in range(phase_ticks, self.stop_ticks, period_ticks):
                yield at(tick, Phase.SAMPLE)
                for ch in channels:
                    ch.sample(tick)
            return
        for tick, local in clock.instants(period_ticks, phase_ticks, self.stop_ticks):
            yield at(tick, Phase.SAMPLE)
            for ch in channels:
                ch.sample(tick, local)

    def _control_process(
        self, names: list[str], clock: LocalClock | None = None, group: CompiledGroup | None = None
    ) -> Generator[Event, Any, None]:
        """The controllers' common clock: every ``control_period``, each follower in
        scenario order reads its plant, updates its observer and computes U_i(t). One
        process for all of them (they sample at the same instants) saves N − 1 events
        per instant; the order within the CONTROL phase is the same as with one each.
        Followers on a clock of their own (``network.clocks``) have a process of their own.
        With a compiled ``group``, each wake-up runs every instant up to the next other
        event in one compiled call per follower (``engine/compiled_control.py``)."""
        followers = [self.followers[n] for n in names]
        limits = [self.sc.follower_configs[n].divergence_limit for n in names]
        period = self.tb.ticks(self.sc.time.control_period)
        dt = self.sc.time.control_period
        at = self.scheduler.at
        if group is not None:  # runs of instants up to the next other event, compiled
            tick = 0
            while tick < self.stop_ticks:
                yield at(tick, Phase.CONTROL)
                if self.interrupt.requested:
                    raise KeyboardInterrupt
                tick += group.run(tick) * period
            return
        seconds = self.tb.seconds
        F = self.F
        if clock is None:
            instants: Any = range(0, self.stop_ticks, period)
        else:
            instants = (tick for tick, _ in clock.instants(period, 0, self.stop_ticks))
        step = self._control_step
        for tick in instants:
            yield at(tick, Phase.CONTROL)
            if self.interrupt.requested:
                raise KeyboardInterrupt
            t = seconds(tick)
            v = self.leader_state(tick)
            y0 = float(F @ v)
            for f, limit in zip(followers, limits, strict=True):
                try:
                    step(f, tick, t, v, y0, period, limit, dt)
                except CorpetError:
                    raise
                except (ArithmeticError, ValueError) as exc:  # a model evaluated outside its domain
                    raise build.model_error(exc, f.name, t) from exc
            self.time = t

    def _compiled_group(self, names: list[str]) -> CompiledGroup | None:
        """The compiled runner of a control group when every follower allows it (else
        None); records each follower's control path."""
        followers = [self.followers[n] for n in names]
        reasons = {f.name: compiled_control.why_not(f, self) for f in followers}
        if not self.compiled_control:
            reasons = dict.fromkeys(reasons, "compiled control is off")
        elif any(reasons.values()):
            blocked = ", ".join(f"{n}: {r}" for n, r in reasons.items() if r)
            reasons = {
                n: r or f"another follower of its control group cannot ({blocked})"
                for n, r in reasons.items()
            }
        self.control_paths.update({n: r or "compiled" for n, r in reasons.items()})
        if any(r for r in reasons.values()):
            return None
        limits = [self.sc.follower_configs[n].divergence_limit for n in names]
        return CompiledGroup(self, followers, limits)

    def _estimate(self, f: Follower, x: Array, tick: int) -> Array:
        """The state the control law sees: X_i, or with PETM-B the filter's X̂_i + F v̂_i."""
        filt = f.filter
        if filt is None:
            return x
        obs = f.observer
        if tick > 0:
            filt.step(self.sc.time.control_period, obs.v_hat, obs.S_hat, self._delayed_input(f, tick))
        return np.array([filt.x_hat + float(self.F @ obs.v_hat)])

    def _delayed_input(self, f: Follower, tick: int) -> float:
        """U_i(t − D̂_i) from the law (a plug-in's failure names it, the follower and t)."""
        if f.law == BUILT_IN_LAW:
            return f.controller.delayed_input()
        t = self.tb.seconds(tick)
        try:
            value = f.controller.delayed_input()
        except CorpetError:
            raise
        except Exception as exc:
            raise law_error(exc, f.law, f.name, t) from exc
        return law_output(value, f.law, f.name, t, "its delayed_input returned")

    def _control_step(
        self, f: Follower, tick: int, t: float, v: Array, y0: float, period: int, limit: float, dt: float
    ) -> None:
        """One follower at one control instant: observer to t, plant to t and read, U_i(t),
        its release into the delay line, the metrics (the control path: kept flat)."""
        obs = f.observer
        obs.advance_to(t)
        plant = f.plant
        plant.step_to(t)
        x = f.x
        plant.read_into(x)
        y = x[0]
        if abs(y) > limit:
            raise build.divergence_error(f.name, plant, float(y), limit, t)
        state = x if f.filter is None else self._estimate(f, x, tick)
        try:
            U = f.controller.update(state, obs.S_hat, obs.v_hat)
        except CorpetError:
            raise
        except Exception as exc:  # the predictor's model outside its domain: model_error
            if f.law == BUILT_IN_LAW:
                raise
            raise law_error(exc, f.law, f.name, t) from exc
        if type(U) is not float:  # a plug-in's result: one real number (laws.law_output)
            U = law_output(U, f.law, f.name, t)
        if not math.isfinite(U):
            raise build.input_error(f.name, t, f.law)
        if f.aligned:  # _schedule_release, inlined for the common case
            line = f.delay_line
            line.push(tick, U)
            if tick >= f.delay_ticks:
                f.u_applied = line.release(tick)
                plant.set_input(0, f.u_applied)
        else:
            self._schedule_release(f, tick, U, period)
        if f.disturbance is not None:
            plant.set_input(1, f.disturbance(t))
        m = f.metrics
        m.add(t, float(y) - y0, dt)
        if t >= m.tail_start:
            m.add_observer(*estimate_errors(obs.S_hat, self.S, obs.v_hat, v))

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
        plant = f.plant
        line = f.delay_line

        def apply() -> None:
            plant.step_to(self.tb.seconds(release))
            f.u_applied = line.release(release)
            plant.set_input(0, f.u_applied)

        self.scheduler.call_at(release, Phase.PLANT, apply)

    def _record_process(self) -> Generator[Event, Any, None]:
        at = self.scheduler.at
        while self._record_next <= self.stop_ticks:  # the last row is at the stop time itself
            tick = self._record_next
            yield at(tick, Phase.RECORD)
            if tick == self._record_next:  # else recorded already, by record_before
                self._record_at(tick)

    def _record_at(self, tick: int) -> None:
        self._record(tick)
        self._record_next = tick + self._record_ticks
        if self._progress is not None:
            self._progress(self.tb.seconds(tick))

    def record_before(self, tick: int) -> None:
        """Record the rows due before ``tick`` now: a compiled call that fails at ``tick``
        ran past the record instants before it, whose events have not run yet."""
        while self._record_next < tick:
            self._record_at(self._record_next)

    def signal_header(self) -> list[str]:
        cols = ["t"] + ([f"v{k + 1}" for k in range(self.nv)] + ["y0"] if self.sc.leader is not None else [])
        for name, f in self.followers.items():
            cols += [f"y_{name}", f"e_{name}", f"U_{name}", f"u_applied_{name}"]
            cols += [f"x{k + 1}_{name}" for k in range(1, f.n)]
            cols += [f"vhat{k + 1}_{name}" for k in range(self.nv)]
            cols += [f"Shat{r + 1}{c + 1}_{name}" for r in range(self.nv) for c in range(self.nv)]
            if f.filter is not None:
                cols.append(f"xhat_{name}")
        for st in self.structures:
            cols += st.columns()
        return cols

    def _record(self, tick: int) -> None:
        if self.recorder is None:
            return
        t = self.tb.seconds(tick)
        group = self._compiled
        k = -1 if group is None else group.holds(tick)
        held = group if k >= 0 else None  # a compiled call ran this instant and kept its row
        if self.sc.leader is None:
            row = [t]
            for st in self.structures:
                row += st.row(tick)
            self.recorder.signal(row)
            return
        if held is not None:
            v, y0 = held.leader(k)
        else:
            v = self.leader_state(tick)
            y0 = float(self.F @ v)
        row = [t, *v.tolist(), y0]
        for f in self.followers.values():
            if held is not None and f.name in held.index:
                row += held.row(f.name, k, y0)
                continue
            f.observer.advance_to(t)
            x = self._read_plant(f, t)
            obs = f.observer
            U = f.controller.last_output
            if type(U) is not float:  # a plug-in's: one real number, as update's (laws.law_output)
                U = law_output(U, f.law, f.name, t, "its last_output is")
            row += build.row_cells(x, y0, U, f.u_applied, obs.v_hat, obs.S_hat)
            if f.filter is not None:
                row.append(f.filter.x_hat)
        for st in self.structures:
            row += st.row(tick)
        self.recorder.signal(row)

    # ----------------------------------------------------------------- run
    def run(self, until: float | None = None) -> None:
        """Run to the stop time, or through every event at instants ≤ ``until`` (a number
        of seconds; beyond the stop time it means the stop time). On failure the state up
        to the failure stays readable. A simulation runs forward only: ``until`` before
        the instant an earlier ``run`` went through is refused (ScenarioError); the same
        instant again does nothing. A closed simulation raises SimulationClosedError."""
        if self.closed:
            raise SimulationClosedError()
        target = self.stop if until is None else min(self._until_seconds(until), self.stop)
        ticks = self.tb.ticks(target)
        if ticks < self._until_ticks:
            reached = self.tb.round(self.tb.seconds(self._until_ticks))
            raise ScenarioError(
                [
                    Problem(
                        f"{target:g} s is before the instant the simulation has run through ({reached:g} s)",
                        field="run(until=...)",
                        hint="a simulation runs forward only; build a new one to run from the start",
                    )
                ]
            )
        self._until_ticks = ticks
        end = ticks + 1
        if end <= int(self.env.now):
            return
        try:
            self.env.run(until=end)
        except CorpetError as exc:
            self._reached_ticks = min(end, int(self.env.now) + 1)
            # SimPy re-raises a process's exception as a copy made from its args, with the
            # original as __cause__: raise the original, which knows agent, FMU and time
            original = exc.__cause__ if isinstance(exc.__cause__, CorpetError) else exc
            raise original from original.__cause__
        except BaseException:  # an interruption (Ctrl-C): the state so far stays readable
            self._reached_ticks = min(end, int(self.env.now) + 1)
            raise
        else:
            self._reached_ticks = end
        finally:
            if self._compiled is not None:
                self._compiled.release()
        if target >= self.stop:
            for st in self.structures:
                st.finish(self.stop)  # plants to the stop time: final norms, costs
            self.complete = True

    @staticmethod
    def _until_seconds(until: Any) -> float:
        """``until`` as seconds: a real number, finite and not negative (a bool or a string
        is not a time)."""
        if isinstance(until, bool) or not isinstance(until, int | float | np.integer | np.floating):
            raise ScenarioError(
                [
                    Problem(
                        f"expected a number of seconds, got {until!r} (a {type(until).__name__})",
                        field="run(until=...)",
                        hint="give a number, e.g. until=0.5",
                    )
                ]
            )
        seconds = float(until)
        if not math.isfinite(seconds) or seconds < 0:
            raise ScenarioError(
                [
                    Problem(
                        f"expected a finite time ≥ 0 s, got {seconds!r}",
                        field="run(until=...)",
                        hint="give a time between 0 and the stop time, or run() to run to the stop",
                    )
                ]
            )
        return seconds

    @property
    def events_scheduled(self) -> int:
        return self.scheduler.count

    @property
    def simulated_time(self) -> float:
        """The span the run has simulated: the stop time once complete, else the last
        control instant it finished."""
        return self.stop if self.complete else self.tb.round(self.time)

    def settle_medium(self) -> None:
        """Bring what the shared medium decides without events (CAN's led traffic) to where
        the kernel's events have run: every tick before ``_reached_ticks`` (after a failure,
        the failure's own instant included: docs/nodes.md)."""
        if self.medium is not None:
            self.medium.settle(min(self.stop_ticks, self._reached_ticks))

    def finish(self) -> None:
        """End the recording: log the transmissions still in flight and flush."""
        if self.finished:
            return
        self.finished = True
        if self.medium is not None:  # messages still wholly queued: "queued", not "in_flight"
            self.settle_medium()
            self.medium.mark_queued()
        if isinstance(self.medium, CanBus):
            self.medium.flush_frames()
        self.log.finish()
        if self.recorder is not None:
            self.recorder.flush()

    def close(self) -> None:
        """Free the plant FMUs (safe to call twice). What was simulated stays readable
        (``report()``, ``result()``); running on raises SimulationClosedError."""
        self.closed = True
        for f in self.followers.values():
            f.plant.close()
        for st in self.structures:
            st.close()
