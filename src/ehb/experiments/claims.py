"""What an experiment returns: its measured numbers and the paper's claims.

Every figure function of ``ehb.experiments`` returns an :class:`Experiment`;
``ehb reproduce`` writes it to ``results.json`` and ``index.html``. A
:class:`Claim` holds one statement of the paper, the number measured for it on
our plant, and whether the number bears the statement out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Claim:
    """One statement of the paper, the number measured for it, and the verdict."""

    name: str
    paper: str
    measured: Any
    passed: bool

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "paper": self.paper, "measured": self.measured,
                "passed": bool(self.passed)}


@dataclass
class Experiment:
    """What one figure's run produced."""

    figure: str
    title: str
    files: list[str] = field(default_factory=list)
    values: dict[str, Any] = field(default_factory=dict)
    claims: list[Claim] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"figure": self.figure, "title": self.title, "files": self.files,
                "values": self.values, "claims": [c.to_dict() for c in self.claims]}
