"""planrl's user-facing errors: one base class, so the CLI can print one line instead of a traceback.

Each message says what is wrong, where (file, line, field or option) and how to fix it. ``planrl`` prints
``planrl: error: <message>`` and exits 2; ``planrl --debug ...`` shows the traceback instead.
"""

from __future__ import annotations

import difflib
import numbers
from collections.abc import Iterable


class PlanRLError(Exception):
    """Base of every error planrl raises on bad input; its message is the whole story."""


class ConfigError(PlanRLError, ValueError):
    """An option or combination of options that cannot work; names the option."""


class DataError(PlanRLError, ValueError):
    """Input data that cannot be read as it stands; names the file, line and field."""


class MissingFileError(PlanRLError, FileNotFoundError):
    """A file a command needs does not exist; names the command that makes it where there is one."""


def find_planrl_error(err: BaseException | None) -> PlanRLError | None:
    """The first :class:`PlanRLError` in ``err``'s chain of explicit causes (``raise ... from``: how
    libraries such as jsonargparse wrap the errors raised while they build objects). An error raised
    while another was being handled is not its cause, so an internal failure is never shown as one."""
    seen: set[int] = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, PlanRLError):
            return err
        seen.add(id(err))
        err = err.__cause__
    return None


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the one of ``choices`` closest to ``name``; empty when none is close."""
    found = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {found[0]!r}?)" if found else ""


def check_count(option: str, value: object, minimum: int = 1) -> int:
    """``value`` as an int of at least ``minimum`` (a batch size, a count); otherwise a ConfigError naming
    ``option``, raised while the objects are built, before a run writes anything (torch would reject a
    batch size of -4 only once the first loader is made, after the run's folder exists)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        kind = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ConfigError(f"{option}={value!r}: must be {kind}")
    return int(value)
