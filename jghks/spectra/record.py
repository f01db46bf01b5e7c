"""The solve record: how a spectrum was computed, one typed object for every path.

Every solver path fills one :class:`SolveRecord` (``Spectrum.info``): the problem (operator,
boundary condition, Hodge stars: read from the :class:`~jghks.operators.pencil.Pencil` by
:meth:`SolveRecord.of`), what ran (solver, driver, factorization, shift, the split of the exact
sequence), what was checked (the inertia count, the residual of every pair) and what was
retried. Every entry is a typed attribute (``None``: not recorded on this path); the record has
slots, so a misspelt attribute is an error rather than a silent new entry. :meth:`to_dict`
gives the JSON that ``jghks compute`` stores. It is host data: never part of a spectrum's
pytree.
"""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass(eq=False, slots=True)
class SolveRecord:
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
        threads: threads of the exact sequence (1 or 2).
        harmonic_expected: harmonic 1-forms the topology predicts (Delta1, exact sequence).
        split: the exact sequence's split point and counts {"tau", "exact", "harmonic+coexact"}.
        delta0, coexact, harmonic: the records of the exact sequence's parts (nested dicts).
        face_iteration: why the co-exact part fell back from faces to edges.
        components: a mesh solved one component at a time: {"n", "drivers", ...}.
        scale: the pencil's scale (:attr:`jghks.operators.pencil.Pencil.scale`, about the first
            nonzero eigenvalue): what zero modes are judged against (:func:`jghks.time_scales`).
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
    threads: int | None = None
    harmonic_expected: int | None = None
    split: dict | None = None
    delta0: dict | None = None
    coexact: dict | None = None
    harmonic: dict | None = None
    face_iteration: str | None = None
    components: dict | None = None
    scale: float | None = None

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
        return dataclasses.replace(self)

    def take(self, other: SolveRecord) -> None:
        """Every entry ``other`` recorded (not None), written into this record."""
        for name in _FIELDS:
            value = getattr(other, name)
            if value is not None:
                setattr(self, name, value)

    def retried(self) -> None:
        """One more attempt after a failed check."""
        self.retries = (self.retries or 0) + 1

    def __repr__(self) -> str:
        return f"SolveRecord({self.to_dict()!r})"

    def to_dict(self) -> dict:
        """A plain, JSON-ready dict of the recorded entries (nested records converted too)."""
        return {name: _plain(getattr(self, name)) for name in _FIELDS
                if getattr(self, name) is not None}


_FIELDS = tuple(f.name for f in dataclasses.fields(SolveRecord))
def _scale(pencil) -> float | None:
    try:
        return float(pencil.scale)
    except (ValueError, AttributeError):  # a bad mass: the solve says so, in its own words
        return None




def _plain(value):
    if isinstance(value, SolveRecord):
        return value.to_dict()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def as_record(info) -> SolveRecord:
    """``info`` as a record: a record as it is, None as an empty one."""
    if info is None:
        return SolveRecord()
    if isinstance(info, SolveRecord):
        return info
    raise TypeError(f"info must be a jghks.SolveRecord, got {type(info).__name__}")
