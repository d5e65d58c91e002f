"""The frame graph: the passes a renderer can run, and per frame the ones that run, in order.

Each pass declares when it runs (`Pass.runs`) and which named frame resources it
reads and writes (`Pass.reads`, `Pass.writes_for`); nothing else orders them.  For
every resource, its writers run before the pass that both reads and rewrites it (the
blur rewrites the AO in place) and that one before its readers; passes with no
dependency between them keep the order they were declared in.  Two writers of one
resource in one frame, or a cycle, is an error of the declarations, raised when the
frame is ordered.

At AO resolution factor 1 the AO-resolution resources are the full-resolution ones
(Targets.view_z_low is Targets.view_z): their names are aliased before ordering, so a
reader of `view_z_low` follows the writer of `view_z` when no downsample runs.
"""

from __future__ import annotations

from collections.abc import Sequence

from .passes import Frame, Pass

# resource -> the one it is at AO resolution factor 1
FULL_RESOLUTION_ALIASES = {"view_z_low": "view_z", "layer2_view_z_low": "layer2_view_z", "ao": "ao_low"}


class FrameGraph:
    """The passes a renderer holds, in declaration order (which breaks ties)."""

    def __init__(self, passes: list[Pass]):
        names = [p.name for p in passes]
        if len(set(names)) != len(names):
            raise ValueError(f"two passes of one name in {names}")
        self.passes = list(passes)

    def __len__(self) -> int:
        return len(self.passes)

    def __getitem__(self, name: str) -> Pass:
        for p in self.passes:
            if p.name == name:
                return p
        raise KeyError(f"no pass {name!r}; there are {', '.join(p.name for p in self.passes)}")

    def order(self, frame: Frame) -> list[Pass]:
        """The passes `frame` runs, each after those it depends on."""
        alias = FULL_RESOLUTION_ALIASES if frame.targets.factor == 1 else {}
        name = lambda r: alias.get(r, r)
        running = [p for p in self.passes if p.runs(frame)]
        reads = {p.name: {name(r) for r in p.reads} for p in running}
        writes = {p.name: {name(r) for r in p.writes_for(frame)} for p in running}
        after: dict[str, set] = {p.name: set() for p in running}  # pass -> the passes it follows
        for r in set().union(*writes.values()) if writes else ():
            writers = [p.name for p in running if r in writes[p.name] and r not in reads[p.name]]
            updaters = [p.name for p in running if r in writes[p.name] and r in reads[p.name]]
            readers = [p.name for p in running if r in reads[p.name] and r not in writes[p.name]]
            if len(writers) > 1 or len(updaters) > 1:
                raise ValueError(f"frame resource {r!r} has two writers in one frame: {writers + updaters}")
            for a, later in ((writers, updaters + readers), (updaters, readers)):
                for p in later:
                    after[p].update(a)
        ordered: list[Pass] = []
        left = list(running)
        while left:
            ready = next((p for p in left if after[p.name] <= {q.name for q in ordered}), None)
            if ready is None:
                raise ValueError(f"the passes {[p.name for p in left]} depend on each other")
            ordered.append(ready)
            left.remove(ready)
        return ordered

    def encode(self, enc, frame: Frame, pipes, res, slot=None, until: str | None = None, done: Sequence = ()) -> list:
        """Encode the frame's passes in order into `enc`, leaving out those `done` (encoded
        already) and stopping after pass `until`; pass i gets timestamp writes slot(len(done)
        + i) (slot None: untimed).  Returns the passes encoded, in order."""
        encoded: list[Pass] = []
        for p in self.order(frame):
            if p in done:
                continue
            p.encode(enc, frame, pipes, res, slot(len(done) + len(encoded)) if slot else None)
            encoded.append(p)
            if p.name == until:
                break
        return encoded

    def source(self, frame: Frame, reader: Pass | None, resource: str):
        """The texture holding `resource` where `reader` runs in `frame` (None: after every
        pass): the output of the last pass before it that writes the resource."""
        alias = FULL_RESOLUTION_ALIASES if frame.targets.factor == 1 else {}
        resource = alias.get(resource, resource)
        found = None
        for p in self.order(frame):
            if p is reader:
                break
            if resource in {alias.get(r, r) for r in p.writes_for(frame)}:
                found = p
        if found is None:
            raise ValueError(f"no pass before {getattr(reader, 'name', 'the end')!r} writes {resource!r}")
        return found.output(frame, resource)
