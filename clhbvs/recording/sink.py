"""The sink interface the loop writes to, a forwarding base, fan-out and an in-memory sink."""

from __future__ import annotations

from collections.abc import Callable

from clhbvs.recording.records import Event, Record


class Sink:
    """Receives every record of a run (records.py) and the end of each tick. A no-op."""

    def write(self, record: Record) -> None:
        """One record; a sink ignores the types it does not handle."""

    def end_tick(self, t: float) -> None:
        """The tick at sim time t is complete (a place to flush whole ticks)."""

    def close(self) -> None:
        """Finish the output (flush, index, close files)."""


class Forward(Sink):
    """Passes every call on to ``targets``; subclasses override ``forward`` alone."""

    def __init__(self, *targets: Sink):
        self.targets = targets

    def forward(self, method: Callable[[Sink], None]) -> None:
        for s in self.targets:
            method(s)

    def write(self, record: Record) -> None:
        self.forward(lambda s: s.write(record))

    def end_tick(self, t: float) -> None:
        self.forward(lambda s: s.end_tick(t))

    def close(self) -> None:
        self.forward(lambda s: s.close())


class FanOut(Forward):
    """Every record to each of several sinks, in order: by plain loops (a call through
    ``forward`` and a closure costs twice as much; a paper run makes 12 000 such calls)."""

    def __init__(self, sinks: list[Sink]):
        super().__init__(*sinks)

    def write(self, record: Record) -> None:
        for s in self.targets:
            s.write(record)

    def end_tick(self, t: float) -> None:
        for s in self.targets:
            s.end_tick(t)


class MemorySink(Sink):
    """Keeps every record in memory (tests, notebooks)."""

    def __init__(self):
        self.records: list[Record] = []
        self.ticks_ended: list[float] = []
        self.closed = False

    def write(self, record: Record) -> None:
        self.records.append(record)

    def end_tick(self, t: float) -> None:
        self.ticks_ended.append(t)

    def close(self) -> None:
        self.closed = True

    def of(self, kind: type) -> list:
        return [r for r in self.records if isinstance(r, kind)]

    @property
    def events(self) -> list[Event]:
        return self.of(Event)
