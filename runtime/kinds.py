"""The paper's five kinds of element, in one table (its Fig. 2): the letter that names each, how
many indices its symbol has, which peers it exchanges buffers with, and the destinations its
transition functions ${}^{a,b}f$ may have. The checker enforces the notation with it and the
runtime asks it which elements are devices; it imports nothing, so both may use it."""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


@dataclass(frozen=True)
class _Row:
    letter: str
    text: str  # as written in a spec
    index_count: int  # a_j's j, then the element's own number for those that an agent has several of
    peers: tuple[str, ...]
    destinations: tuple[str, ...]  # the b of ^{a,b}f; () for real elements, which have no functions


class ElementKind(str, Enum):
    """Compares equal to its value (``"real_effector"``...), the form generated modules use."""

    REAL_EFFECTOR = "real_effector"
    REAL_RECEPTOR = "real_receptor"
    VIRTUAL_EFFECTOR = "virtual_effector"
    VIRTUAL_RECEPTOR = "virtual_receptor"
    CONTROL_SUBSYSTEM = "control_subsystem"

    @property
    def _row(self) -> _Row:
        return _TABLE[self.value]

    @property
    def letter(self) -> str:
        return self._row.letter

    @property
    def text(self) -> str:
        return self._row.text

    @property
    def index_count(self) -> int:
        return self._row.index_count

    @property
    def peers(self) -> tuple[str, ...]:
        return self._row.peers

    @property
    def destinations(self) -> tuple[str, ...]:
        return self._row.destinations

    @property
    def is_device(self) -> bool:
        """Real effectors and receptors are hardware: bound to a device, no functions, no memory."""
        return self.letter in ("E", "R")

    @property
    def single_per_agent(self) -> bool:
        """An agent has one control subsystem and (in the notation) one real effector per index."""
        return self.index_count == 1

    @classmethod
    def of_letter(cls, letter: str) -> "ElementKind":
        return next(k for k in cls if k.letter == letter)


_TABLE = {
    "real_effector": _Row("E", "real effector", 1, ("e",), ()),
    "real_receptor": _Row("R", "real receptor", 2, ("r",), ()),
    "virtual_effector": _Row("e", "virtual effector", 2, ("c", "E"), ("e", "E", "c")),
    "virtual_receptor": _Row("r", "virtual receptor", 2, ("c", "R"), ("r", "R", "c")),
    "control_subsystem": _Row("c", "control subsystem", 1, ("e", "r", "T"), ("c", "e", "r", "T")),
}

#: the peer letter of transmission buffers: ^T_x c_{j,j'} receives from agent a_{j'}, ^T_y c_{j,j'} sends to it
TRANSMISSION = "T"

#: letters of the kinds an agent has one of per agent index (their symbols have one index)
SINGLE_PER_AGENT = frozenset(k.letter for k in ElementKind if k.single_per_agent)
