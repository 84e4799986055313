"""Parameter declarations: each parameter once, with its unit, range and default.

Every component of the core declares the parameters it reads as a tuple of
:class:`Parameter`. The same declarations serve the YAML run files of the
in-process engine, the ROS 2 node parameters and ``--help`` texts, so a value
is validated in one place and an invalid one is rejected at start-up with the
parameter's name and the allowed range (:class:`ParameterError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence


class ParameterError(ValueError):
    """An invalid parameter value; the message names the parameter and its allowed range."""


@dataclass(frozen=True)
class Parameter:
    """One declared parameter.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``float_list``.
    ``low``/``high`` bound numbers (inclusive unless ``low_open``/``high_open``);
    ``choices`` restricts strings; ``even`` requires an even integer.
    """

    name: str
    default: Any
    doc: str
    unit: str = ""
    kind: str = "float"
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    even: bool = False
    allow_inf: bool = False

    def allowed(self) -> str:
        """Human-readable description of the allowed values."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return "a string"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        text = f"{'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open or self.high is None else ']'}"
        if self.kind == "int":
            text = "an integer in " + text
        if self.even:
            text = "an even " + text.removeprefix("an ")
        if self.kind == "float_list":
            text = "a list of numbers, each in " + text
        return text

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to the declared kind, or raise :class:`ParameterError`."""
        bad = ParameterError(f"parameter '{self.name}' = {value!r} is invalid: allowed {self.allowed()}"
                             + (f" [{self.unit}]" if self.unit else ""))
        if self.kind == "bool":
            if isinstance(value, bool):
                return value
            raise bad
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise bad
            return value
        if self.kind == "float_list":
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise bad
            items = list(value)
            if not items:
                raise bad
            return [self._number(v, bad) for v in items]
        return self._number(value, bad)

    def _number(self, value: Any, bad: ParameterError) -> Any:
        if isinstance(value, bool):
            raise bad
        if self.kind == "int":
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int):
                raise bad
            if self.even and value % 2:
                raise bad
        else:
            if isinstance(value, str) and value.strip().lower() in ("inf", ".inf", "infinity"):
                value = math.inf
            if not isinstance(value, (int, float)):
                raise bad
            value = float(value)
            if math.isnan(value) or (math.isinf(value) and not self.allow_inf):
                raise bad
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise bad
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            raise bad
        return value


@dataclass
class ParameterSet:
    """A resolved set of values for a tuple of declarations."""

    declarations: tuple[Parameter, ...]
    values: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["values"][name]
        except KeyError as exc:
            raise AttributeError(name) from exc

    def as_dict(self) -> dict[str, Any]:
        return dict(self.values)


def resolve(declarations: Sequence[Parameter], given: Mapping[str, Any] | None = None,
            *, strict: bool = True, section: str = "") -> ParameterSet:
    """Validate ``given`` against ``declarations`` and fill in defaults.

    With ``strict`` an unknown key is an error too (a typo in a YAML file must
    not be silently ignored).
    """
    given = dict(given or {})
    known = {p.name: p for p in declarations}
    if strict:
        unknown = sorted(set(given) - set(known))
        if unknown:
            where = f" in section '{section}'" if section else ""
            raise ParameterError(f"unknown parameter(s){where}: {', '.join(unknown)}; "
                                 f"known: {', '.join(sorted(known))}")
    values = {name: p.validate(given[name]) if name in given else p.default
              for name, p in known.items()}
    return ParameterSet(tuple(declarations), values)


def describe(declarations: Sequence[Parameter]) -> str:
    """A table of the declarations for ``--help`` output and docs."""
    lines = []
    for p in declarations:
        unit = f" [{p.unit}]" if p.unit else ""
        lines.append(f"  {p.name} (default {p.default!r}{unit}; {p.allowed()})\n      {p.doc}")
    return "\n".join(lines)
