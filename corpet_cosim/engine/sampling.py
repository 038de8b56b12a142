"""One true-time sampling clock's observer channels decided in one compiled call.

At a sampling instant τ every channel of a clock samples in turn (``Channel.sample``: read
the sender's Ŝ_j(τ), v̂_j(τ), compare with the last transmission, ask the rule, maybe
transmit). For an observer channel with the built-in decaying threshold whose sender is
the leader or a follower of the compiled group that runs its state passes in one call
(``engine/compiled_control.py``: its observers' Ŝ_i, v̂_i are rows of the group's arrays),
the decision needs nothing but those rows and the channel's reference, so
:meth:`ClockBatch.sample` advances each such sender's observer to τ once, decides all these
channels in one call (``kernels.observer_decide_all``, which runs ``observer_decide`` per
channel) and then goes through the channels in their order: a decided channel counts its
sample and transmits when its rule fired; any other channel (a sensor channel, another
rule, a first sample without a reference) samples as before.

Taking the decisions first changes nothing (docs/engine.md, "Sampling"): nothing an
instant's transmission does within the SAMPLE phase reaches a sender's state at τ — a
network message is delivered in the DELIVER phase, and a self channel's broadcast, applied
at once, changes only the rate of an observer its own read has already advanced to τ.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from corpet_cosim.agents.kernels import observer_decide_all
from corpet_cosim.network.channel import _ROUNDOFF, Channel, ObserverChannel
from corpet_cosim.scenario.loader import LEADER

if TYPE_CHECKING:
    from corpet_cosim.engine.simulation import Simulation


class ClockBatch:
    """The channels of one true-time sampling clock, in their order (see the module)."""

    def __init__(self, sim: Simulation, channels: list[Channel]) -> None:
        self.sim = sim
        self.channels = channels
        group = sim._compiled if sim._compiled is not None and sim._compiled.one_call else None
        index = group.index if group is not None else {}
        #: per channel, its index among the decided channels (-1: it samples by itself)
        self.slot: list[int] = []
        decided: list[ObserverChannel] = []
        rows: list[int] = []
        for ch in channels:
            if (
                type(ch) is ObserverChannel
                and ch._thresholds is not None
                and (ch.sender == LEADER or ch.sender in index)
            ):
                self.slot.append(len(decided))
                decided.append(ch)
                rows.append(-1 if ch.sender == LEADER else index[ch.sender])
            else:
                self.slot.append(-1)
        self.decided = decided
        if not decided:
            return
        assert group is not None or all(r < 0 for r in rows)
        nv = sim.nv
        C = len(decided)
        self.rows = np.array(rows, dtype=np.int64)
        self.SR, self.VR, self.TB = np.zeros((C, nv, nv)), np.zeros((C, nv)), np.zeros(C)
        self.deltas = np.array([ch._thresholds[0] for ch in decided if ch._thresholds is not None])
        self.gammas = np.array([ch._thresholds[1] for ch in decided if ch._thresholds is not None])
        self.active = np.zeros(C, dtype=np.int64)
        self.fires = np.zeros(C, dtype=np.bool_)
        self.out = np.zeros(4)
        #: the reference whose values are in SR/VR/TB, per decided channel
        self.refs: list[Any] = [None] * C
        self.SH = group.SH if group is not None else np.zeros((1, nv, nv))
        self.VH = group.VH if group is not None else np.zeros((1, nv))
        self.leader = any(r < 0 for r in rows)
        self.no_leader = np.zeros(nv)
        first: dict[str, None] = {}
        for ch in decided:  # the senders' observers, in the order the channels read them
            if ch.sender != LEADER:
                first.setdefault(ch.sender)
        self.senders = [sim.followers[name].observer for name in first]

    def sample(self, tick: int) -> None:
        """Every channel of the clock samples at ``tick`` (true time), in order."""
        channels = self.channels
        if not self.decided:
            for ch in channels:
                ch.sample(tick)
            return
        sim = self.sim
        t = sim.tb.seconds(tick)
        for obs in self.senders:
            obs.advance_to(t)
        v0 = sim.leader_state(tick) if self.leader else self.no_leader
        active, refs, SR, VR, TB = self.active, self.refs, self.SR, self.VR, self.TB
        deciding = False
        for c, ch in enumerate(self.decided):
            ref = ch.ref
            if ref is None or ch.trigger is not ch._compiled_rule:
                active[c] = 0  # a first sample, or a rule set later: Channel.sample
                continue
            active[c] = 1
            deciding = True
            if ref is not refs[c]:
                SR[c] = ref.S_hat
                VR[c] = ref.v_hat
                TB[c] = ref.t_bar
                refs[c] = ref
        if deciding:  # (not at the first instant: a cold start compiles the kernel later)
            observer_decide_all(
                self.SH, self.VH, sim.S, v0, self.rows, SR, VR, TB, t, self.deltas, self.gammas, _ROUNDOFF,
                active, self.fires, self.out,
            )  # fmt: skip
        fires = self.fires.tolist()
        on = active.tolist()
        for ch, c in zip(channels, self.slot, strict=True):
            if c < 0 or not on[c]:
                ch.sample(tick)
                continue
            ch.stats.samples += 1
            if fires[c]:
                ch.trigger.transmitted(t)
                ch.transmit(tick, ch.payload(ch.read(tick), t))
