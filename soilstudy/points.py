"""What the study's stages hand the runner and get back: a design point, its result, and the
seeds, drawn one by one in the order the stages ask for them."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Point:
    """One design point: contact parameters (natural units), a seed, and any other parameters."""

    label: str
    contact: dict
    seed: int
    extra: dict = field(default_factory=dict)  # overrides of the runs' documents (the extension's bonds)


@dataclass
class PointResult:
    point: Point
    responses: dict  # response -> value (NaN when missing)
    runs: dict  # test -> SimResult
    missing: list  # reasons
    attempts: int = 1


class Seeds:
    """The study's seeds: each call gives the next one after ``first`` (a stage that adds runs
    draws its seeds after the stages before it, so that it changes none of their runs)."""

    def __init__(self, first: int):
        self.last = first

    def __call__(self) -> int:
        self.last += 1
        return self.last
