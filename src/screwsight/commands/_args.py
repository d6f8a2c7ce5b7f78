"""Checks of command-line option values, shared by every subcommand.

argparse only converts (``type=float`` happily gives ``nan``, ``-0.008`` or
``inf``); these check the value against its rule and raise
:class:`OptionError`, which the CLI prints as one line naming the option
(``--head-diameter: must be > 0 m (got -0.008)``) with exit code 2. They run
at the top of a command, before any scene is built or file read, so a bad
option costs nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from ..errors import ScrewsightError

__all__ = ["OptionError", "check_number", "parse_list", "parse_numbers", "parse_seeds", "option_context"]

T = TypeVar("T")


class OptionError(ScrewsightError):
    """A command-line option's value breaks its rule (CLI exit 2)."""


def _g(x: float) -> str:
    return f"{x:g}"


def check_number(value: float, option: str, *, gt: float | None = None, ge: float | None = None,
                 lt: float | None = None, le: float | None = None, unit: str = "") -> float:
    """``value`` if it is finite and within the bounds, else :class:`OptionError`.

    Parameters
    ----------
    value : float
        The converted option value.
    option : str
        Its name as the user typed it (``--head-diameter``), the start of the message.
    gt, ge, lt, le : float, optional
        Bounds: greater than, at least, less than, at most.
    unit : str
        Appended to the bound in the message (``"m"``).

    Returns
    -------
    float
        ``value``, unchanged.

    Raises
    ------
    OptionError
        ``--head-diameter: must be > 0 m (got -0.008)``; NaN and infinities
        are never accepted.
    """
    u = f" {unit}" if unit else ""
    got = f"(got {value!r})" if isinstance(value, str) else f"(got {_g(value)})"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{option}: must be a number {got}") from None
    if not math.isfinite(v):
        raise OptionError(f"{option}: must be a finite number {got}")
    for bound, ok, sign in ((gt, lambda b: v > b, ">"), (ge, lambda b: v >= b, ">="),
                            (lt, lambda b: v < b, "<"), (le, lambda b: v <= b, "<=")):
        if bound is not None and not ok(bound):
            raise OptionError(f"{option}: must be {sign} {_g(bound)}{u} {got}")
    return value


def parse_list(text: str, option: str, convert: Callable[[str], T] = str,  # type: ignore[assignment]
               what: str = "value", max_items: int | None = None) -> list[T]:
    """The items of a comma-separated option, each through ``convert``.

    Empty items (``"10,,20"``, a trailing comma) are ignored; no item at all is an error.

    Raises
    ------
    OptionError
        No item, more than ``max_items``, or an item ``convert`` rejects
        (``ValueError`` or a :class:`ScrewsightError`: its message is kept).
    """
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise OptionError(f"{option}: expected a comma-separated list, got {text!r}")
    if max_items is not None and len(items) > max_items:
        raise OptionError(f"{option}: expected at most {max_items} {what}{'s' if max_items != 1 else ''}, "
                          f"got {len(items)} ({text!r})")
    out = []
    for t in items:
        try:
            out.append(convert(t))
        except ValueError:
            raise OptionError(f"{option}: {t!r} is not a {what}") from None
        except OptionError:
            raise  # already names the option
        except ScrewsightError as exc:
            raise OptionError(f"{option}: {exc}") from None
    return out


def parse_numbers(text: str, option: str, *, max_items: int | None = None, **bounds: float) -> list[float]:
    """A comma-separated list of numbers, each checked with :func:`check_number` (``gt=0, le=1000``...)."""
    unit = str(bounds.pop("unit", ""))
    return parse_list(text, option, lambda t: check_number(float(t), option, unit=unit, **bounds),
                      what="number", max_items=max_items)


def parse_seeds(text: str, option: str, max_items: int | None = None) -> list[int | str]:
    """A comma-separated list of scene seeds (``default`` or non-negative integers, the scene's own rule)."""
    from ..sim.scene import parse_seed

    return parse_list(text, option, parse_seed, what="scene seed", max_items=max_items)


@contextmanager
def option_context(option: str) -> Iterator[None]:
    """Prefix ``option`` to a :class:`ScrewsightError` raised inside: the library's rule, the user's name.

    For a check whose rule lives in the library (a scene seed, the joist
    spacing) so that the rule is not written twice.
    """
    try:
        yield
    except OptionError:
        raise
    except ScrewsightError as exc:
        raise OptionError(f"{option}: {exc}") from None
