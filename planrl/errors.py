"""planrl's user-facing errors: one base class, so the CLI can print one line instead of a traceback.

Each message says what is wrong, where (file, line, field or option) and how to fix it. ``planrl`` prints
``planrl: error: <message>`` and exits 2; ``planrl --debug ...`` shows the traceback instead.
"""

from __future__ import annotations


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
