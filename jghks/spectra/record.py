"""The solve record: how a spectrum was computed, one typed object for every path.

Every solver path fills one :class:`SolveRecord` (``Spectrum.info``): the problem (operator,
boundary condition, Hodge stars), what ran (solver, driver, factorization, shift, the split of
the exact sequence), what was checked (the inertia count, the residual of every pair) and what
was retried. The fields every path shares are typed attributes; path-specific details (the
exact sequence's parts, a component split, a face-iteration fallback) are nested plain dicts in
``extra``. The record is also a mapping (``info["driver"]``, ``info.get("retries", 0)``,
``"residual_max" in info``), so it reads like the dict of 0.1, and :meth:`to_dict` gives the
JSON that ``jghks compute`` stores. It is host data: never part of a spectrum's pytree.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, MutableMapping
from typing import Any


@dataclasses.dataclass(eq=False)
class SolveRecord(MutableMapping):
    """How a spectrum was computed (``None``: not recorded on this path).

    Attributes:
        operator: "Delta0" or "Delta1".
        bc: boundary condition; hodge0: the vertex star used; hodge0_requested: as asked.
        hodge1_stiffness, hodge1_mass: the edge stars (Delta1).
        method: Delta1's "exact-sequence" or "direct".
        mesh_sha256: the mesh's content hash (what a hint is checked against).
        solver: "dense", "shift-invert" or "scipy"; driver: the iteration that ran;
        factorization: the sparse factorization used; sigma: the shift.
        count_check: the inertia count (tau, expected, found) or why none was needed.
        retries: attempts after a failed check.
        residuals: ||K x - lam M x|| / (||K|| ||x||) of every returned pair; residual_max: max.
        min_eval_raw, min_eval_raw_relative: the smallest computed eigenvalue before clipping
            round-off negatives to zero, absolute and relative to the largest.
        scale: the pencil's scale (:attr:`jghks.operators.pencil.Pencil.scale`, about the first
            nonzero eigenvalue): what zero modes are judged against (:func:`jghks.time_scales`).
        extra: everything path-specific (nested dicts).
    """

    operator: str | None = None
    bc: str | None = None
    hodge0: str | None = None
    hodge0_requested: str | None = None
    hodge1_stiffness: str | None = None
    hodge1_mass: str | None = None
    method: str | None = None
    mesh_sha256: str | None = None
    solver: str | None = None
    driver: str | None = None
    factorization: str | None = None
    sigma: float | None = None
    count_check: Any = None
    retries: int | None = None
    residuals: list | None = None
    residual_max: float | None = None
    min_eval_raw: float | None = None
    min_eval_raw_relative: float | None = None
    scale: float | None = None
    extra: dict = dataclasses.field(default_factory=dict)

    # ------------------------------------------------------------------ mapping protocol
    def __getitem__(self, key: str):
        if key in _RECORD_FIELDS:
            value = getattr(self, key)
            if value is None:
                raise KeyError(key)
            return value
        return self.extra[key]

    def __setitem__(self, key: str, value) -> None:
        if key in _RECORD_FIELDS:
            setattr(self, key, value)
        else:
            self.extra[key] = value

    def __delitem__(self, key: str) -> None:
        if key in _RECORD_FIELDS:
            if getattr(self, key) is None:
                raise KeyError(key)
            setattr(self, key, None)
        else:
            del self.extra[key]

    def __iter__(self) -> Iterator[str]:
        yield from (name for name in _RECORD_FIELDS if getattr(self, name) is not None)
        yield from self.extra

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return f"SolveRecord({dict(self)!r})"

    @classmethod
    def of(cls, pencil, **fields) -> SolveRecord:
        """The start of the record of a solve of ``pencil`` (a
        :class:`~jghks.operators.pencil.Pencil`): what the pencil is, read from it."""
        degree1 = pencil.degree == 1
        return cls(operator=pencil.operator, bc=pencil.bc, hodge0=pencil.hodge0,
                   hodge0_requested=pencil.hodge0_requested, mesh_sha256=pencil.mesh_sha256,
                   hodge1_stiffness=pencil.hodge1_stiffness if degree1 else None,
                   hodge1_mass="whitney" if degree1 else None, scale=_scale(pencil), **fields)

    def copy(self) -> SolveRecord:
        return SolveRecord(**{name: getattr(self, name) for name in _RECORD_FIELDS},
                           extra=dict(self.extra))

    def to_dict(self) -> dict:
        """A plain, JSON-ready dict (nested records converted too)."""
        return {key: _plain(value) for key, value in self.items()}


def _scale(pencil) -> float | None:
    try:
        return float(pencil.scale)
    except (ValueError, AttributeError):  # a bad mass: the solve says so, in its own words
        return None


_RECORD_FIELDS = frozenset(f.name for f in dataclasses.fields(SolveRecord) if f.name != "extra")


def _plain(value):
    if isinstance(value, SolveRecord):
        return value.to_dict()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def as_record(info) -> SolveRecord:
    """``info`` as a record: a record as it is, a mapping (or None) copied into a new one."""
    if isinstance(info, SolveRecord):
        return info
    record = SolveRecord()
    record.update(info or {})
    return record
