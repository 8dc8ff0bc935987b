"""Reliability and security checks that print figures (`ecoswarm bench reliability`).

Each section module (``signing``, ``links``, ``fuzz``, ``crash``, ``shared_db``, ``security``,
``soak``) exposes ``run(quick: bool) -> Section``; ``report`` runs them and writes one
markdown file.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Section:
    """One part of the report: a title, markdown body (tables, lists) and its verdict.

    ``goals_met`` is False when any figure misses its goal; ``figures`` holds the headline
    numbers (name -> value with unit in the name, e.g. ``"upload_success_pct_10"``).
    """

    title: str
    markdown: str
    goals_met: bool
    figures: dict[str, float | int | str] = field(default_factory=dict)
