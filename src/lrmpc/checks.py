"""Value checks of the frozen ``...Config`` dataclasses: each config calls them in its ``__post_init__``,
so a bad value is refused where the config is defined, the same way from a scenario file, ``--set``
or Python.

A failed check raises :class:`ConfigError` (a ``ValueError``) naming the config, the field, what it
must be and the value given; it carries ``field`` so that the CLI can name its flag instead
(:func:`lrmpc.cli.common.config_error_message`). Standard library only: every layer may use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class ConfigError(ValueError):
    """A config field with a value out of its range: ``"<owner>.<field> must be <requirement>, got <value>"``.
    ``owner``: the config's name (or what it configures, e.g. a method name), ``field``, ``requirement``
    (``"> 0"``, ``"one of a, b"``), ``value``."""

    def __init__(self, owner: str, field: str, requirement: str, value):
        self.owner, self.field, self.requirement, self.value = owner, field, requirement, value
        super().__init__(f"{owner}.{field} must be {requirement}, got {value!r}")

    def renamed(self, owner: str) -> ConfigError:
        """The same error, its field attributed to ``owner`` (e.g. the method a planner config belongs to)."""
        return ConfigError(owner, self.field, self.requirement, self.value)


def _owner(config) -> str:
    return config if isinstance(config, str) else type(config).__name__


def _number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def require(config, field: str, ok: bool, requirement: str) -> None:
    """Raise :class:`ConfigError` for ``config.field`` unless ``ok``."""
    if not ok:
        value = getattr(config, field) if not isinstance(config, str) else None
        raise ConfigError(_owner(config), field, requirement, value)


def positive(config, *fields: str, optional: bool = False) -> None:
    """Each field a finite number ``> 0`` (``optional``: or None)."""
    for f in fields:
        v = getattr(config, f)
        require(config, f, (optional and v is None) or (_number(v) and v > 0), "> 0" + (" or None" if optional else ""))


def non_negative(config, *fields: str, optional: bool = False) -> None:
    """Each field a finite number ``>= 0`` (``optional``: or None)."""
    for f in fields:
        v = getattr(config, f)
        require(
            config, f, (optional and v is None) or (_number(v) and v >= 0), ">= 0" + (" or None" if optional else "")
        )


def finite(config, *fields: str) -> None:
    """Each field a finite number."""
    for f in fields:
        require(config, f, _number(getattr(config, f)), "a finite number")


def integer_at_least(config, low: int, *fields: str, optional: bool = False) -> None:
    """Each field an integer ``>= low`` (``optional``: or None)."""
    for f in fields:
        v = getattr(config, f)
        ok = (optional and v is None) or (isinstance(v, int) and not isinstance(v, bool) and v >= low)
        require(config, f, ok, f"an integer >= {low}" + (" or None" if optional else ""))


def in_interval(config, field: str, low: float, high: float, *, open_low: bool = False, open_high: bool = False):
    """The field a finite number in ``[low, high]`` (``open_low`` / ``open_high``: that end excluded)."""
    v = getattr(config, field)
    ok = _number(v) and (v > low if open_low else v >= low) and (v < high if open_high else v <= high)
    require(config, field, ok, f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}")


def one_of(config, field: str, choices: Iterable) -> None:
    """The field one of ``choices``."""
    choices = tuple(choices)
    require(config, field, getattr(config, field) in choices, "one of " + ", ".join(map(str, choices)))
