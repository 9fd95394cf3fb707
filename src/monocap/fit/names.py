"""The names of the fit objective's terms, checked where a stage or a caller names them.

A term is named after what it measures: ``<group>_2d`` for each keypoint group (F^B_2D,
F^LH_2D, F^RH_2D, the paper's foot term F^T, the face term F^F), ``<group>_pof`` for the
groups with POFs, ``<group>_prior`` for the body model's pose-prior blocks,
``body_learned_prior`` for the learned mixture, ``shape`` (R^phi) and ``expression``
(R^sigma). Members are their names as strings, so the ``term_names`` of fit records are
unchanged (docs/format.md). A new term needs a member
here: naming one that is not (a typo in a :class:`~monocap.fit.solver.StageSpec`) raises
instead of silently dropping the term.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import Enum

from monocap.skeleton import Group


class Term(str, Enum):
    body_2d = "body_2d"
    L_hand_2d = "L_hand_2d"
    R_hand_2d = "R_hand_2d"
    L_foot_2d = "L_foot_2d"
    R_foot_2d = "R_foot_2d"
    face_2d = "face_2d"
    body_pof = "body_pof"
    L_hand_pof = "L_hand_pof"
    R_hand_pof = "R_hand_pof"
    body_prior = "body_prior"
    L_hand_prior = "L_hand_prior"
    R_hand_prior = "R_hand_prior"
    body_learned_prior = "body_learned_prior"  # the learned mixture (monocap.fit.pose_prior)
    shape = "shape"
    expression = "expression"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @staticmethod
    def keypoints_2d(group: Group | str) -> Term:
        return Term(f"{Group.parse(group)}_2d")

    @staticmethod
    def pof(group: Group | str) -> Term:
        return Term(f"{Group.parse(group)}_pof")

    @staticmethod
    def prior(group: Group | str) -> Term:
        return Term(f"{Group.parse(group)}_prior")


def terms(names: Iterable[Term | str]) -> tuple[Term, ...]:
    """``names`` as terms; ValueError naming the unknown ones (and the known) otherwise."""
    names = tuple(names)
    unknown = [n for n in names if n not in Term._value2member_map_]
    if unknown:
        known = ", ".join(t.value for t in Term)
        raise ValueError(f"unknown fit term names {unknown} (known: {known})")
    return tuple(Term(n) for n in names)
