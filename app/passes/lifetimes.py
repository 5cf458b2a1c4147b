"""Texture lifetimes over one frame's passes, and the aliasing they allow (a frame graph's
transient resources, as in Frostbite's FrameGraph or Falcor's render graph).

A texture lives from the pass that first writes it to the last pass that reads or writes
it. A history texture holds last frame's content from the frame's start to its last
reader; after that nothing reads it (next frame's history is the swapped-in partner), so
its memory is free. A texture read next frame (a pass's `carried`) or by the host after
the frame (`keep`: the EXR's layers) lives to the frame's end; a carried one is never
aliased at all. Two textures of one format and size (Resource.scale) whose lifetimes do
not overlap may share one texture: the later name aliases the earlier. A pass that reads an
input only at the texel it writes may write an output in place of it (Pass.in_place) where
it is the input's last user: the temporal blend over the noisy signal.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from app.passes.base import Pass


@dataclass(frozen=True)
class Lifetime:
    format: str
    scale: int       # Resource.scale: textures share memory only at the same size
    first: int       # index of the first pass that uses it (-1: alive from the frame's start)
    last: int        # index of the last (len(passes): alive past the frame's end)
    carried: bool    # read next frame: never shares memory

    def overlaps(self, other: Lifetime) -> bool:
        return self.first <= other.last and other.first <= self.last


def lifetimes(passes: Sequence[Pass], keep: Iterable[str] = ()) -> dict[str, Lifetime]:
    """Each texture the passes declare (outputs and history), with its lifetime. A pass
    that reads and writes a texture uses both at once: lifetimes that touch one pass
    overlap."""
    end = len(passes)
    formats: dict[str, tuple[str, int]] = {}
    uses: dict[str, list[int]] = {}
    history: set[str] = set()
    carried: set[str] = set()
    for index, p in enumerate(passes):
        for name, resource in {**p.outputs, **p.history}.items():
            formats.setdefault(name, (resource.format, resource.scale))
        history.update(p.history)
        carried.update(p.carried)
        for name in {*p.inputs, *p.outputs, *p.history, *p.samplers.values(),
                     *p.images.values()}:
            uses.setdefault(name, []).append(index)
    kept = set(keep) | carried
    return {name: Lifetime(fmt, scale,
                           -1 if name in history or name in carried else min(uses[name]),
                           end if name in kept else max(uses[name]), name in carried)
            for name, (fmt, scale) in formats.items()}


def in_place(passes: Sequence[Pass], keep: Iterable[str] = ()) -> dict[str, str]:
    """Output -> the input whose texture it takes: a pass's `in_place` pairs whose input
    this pass is the last to use (not kept, not read next frame) and has its format."""
    return _in_place(passes, lifetimes(passes, keep))


def _in_place(passes: Sequence[Pass], spans: dict[str, Lifetime]) -> dict[str, str]:
    return {output: source for index, p in enumerate(passes)
            for output, source in p.in_place.items()
            if spans[source].last == index and not spans[source].carried
            and (spans[source].format, spans[source].scale)
            == (spans[output].format, spans[output].scale)}


def aliases(passes: Sequence[Pass], keep: Iterable[str] = ()) -> dict[str, str]:
    """Name -> the earlier name whose texture it may use: an in-place output its input's
    (right after the input, whose first use is the earlier), and otherwise greedily,
    in order of first use, each texture takes the first texture of its format and scale
    whose every user is dead by then."""
    spans = lifetimes(passes, keep)
    taken = _in_place(passes, spans)
    users: dict[str, list[Lifetime]] = {}  # a texture's first name -> every user's lifetime
    result: dict[str, str] = {}
    # An in-place output comes right after its input (whose first use is the earlier).
    order = sorted(spans, key=lambda name: spans[taken.get(name, name)].first)
    for name in order:
        span = spans[name]
        if name in taken:  # alive with its input at one pass: the pair's exception
            owner = result.get(taken[name], taken[name])
            users[owner].append(span)  # a later texture must miss both (and a carried one)
            result[name] = owner
            continue
        owner = None if span.carried else next(
            (o for o, us in users.items()
             if all((u.format, u.scale) == (span.format, span.scale) and not u.carried
                    and not u.overlaps(span) for u in us)), None)
        if owner is None:
            users[name] = [span]
        else:
            users[owner].append(span)
            result[name] = owner
    return result
