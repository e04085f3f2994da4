"""LightningCLI's parser for planrl: a config that does not parse is one ``ConfigError`` line, no usage.

jsonargparse answers a bad config with the whole usage (some 80 lines) and a message that may span ten
more: a YAML syntax error names ``"<unicode string>"`` instead of the ``-c`` file, and an unknown key of a
module comes as a Union's list of failed subtypes. :class:`OneLineParser` raises a
:class:`~planrl.errors.ConfigError` instead, which ``planrl`` prints as ``planrl: error: ...`` (exit 2):

- a YAML syntax error: the ``-c`` file, its line and column;
- an unknown option, in a ``-c`` file or on the command line: its full key, the closest valid name and the
  ``-c`` file that sets it;
- any other parse error: jsonargparse's message on one line.
"""

from __future__ import annotations

import importlib
import inspect
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from lightning.pytorch.cli import LightningArgumentParser

from planrl.errors import ConfigError, did_you_mean

#: jsonargparse's lines that only describe a Union's alternatives, not what is wrong.
_NOISE = ("Subtypes:", "Errors:", "Given value type:", "Does not validate against any of the Union subtypes",
          "- Expected a <class 'NoneType'>")  # fmt: skip


class OneLineParser(LightningArgumentParser):
    """LightningCLI's parser, whose errors are one :class:`ConfigError` line (module docstring)."""

    #: The command line of the last parse, whose ``-c`` files an error names (a nested parser reports it).
    given: list[str] = []

    def parse_args(self, args: Sequence[str] | None = None, *rest: Any, **kwargs: Any):  # noqa: D102
        OneLineParser.given = [str(a) for a in (sys.argv[1:] if args is None else args)]
        check_config_files(OneLineParser.given)
        return super().parse_args(args, *rest, **kwargs)

    def error(self, message: str, ex: Exception | None = None):  # noqa: D102
        if not self.exit_on_error:  # jsonargparse's own nested parsers: it tries them and catches this
            return super().error(message, ex)
        parser = getattr(ex, "subcommand_parser", None) or self
        raise ConfigError(one_line(message, parser, config_files(OneLineParser.given))) from ex


def config_files(args: Iterable[Any]) -> list[Path]:
    """The ``-c`` / ``--config`` files among command-line ``args`` that exist (a value may be inline YAML)."""
    args, found = [str(a) for a in args], []
    for i, arg in enumerate(args):
        value = args[i + 1] if arg in ("-c", "--config") and i + 1 < len(args) else None
        value = arg.split("=", 1)[1] if arg.startswith("--config=") else value
        if value and Path(value).is_file():
            found.append(Path(value))
    return found


def check_config_files(args: Iterable[Any]) -> None:
    """Raise a ConfigError naming the file, line and column of the first ``-c`` file that is not YAML."""
    for path in config_files(args):
        try:
            yaml.safe_load(path.read_text())
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark or err.context_mark
            where = f"{path}, line {mark.line + 1}, column {mark.column + 1}" if mark else str(path)
            what = " ".join(str(p) for p in (err.context, err.problem) if p)
            raise ConfigError(f"{where}: not valid YAML: {what}") from None
        except yaml.YAMLError as err:
            raise ConfigError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None


def one_line(message: str, parser: Any, files: Sequence[Path] = ()) -> str:
    """jsonargparse's ``message`` on one line; an unknown option named by its full key with the closest
    valid name (``parser``'s own options, or those of the class it was given to) and the file that sets it."""
    unknown = _unknown_option(message, parser)
    if unknown is None:
        lines = [
            ln.strip() for ln in message.splitlines() if ln.strip() and not ln.strip().startswith(_NOISE)
        ]
        text = re.sub(r'Parser key "([^"]+)":', r"\1:", " ".join(ln.removeprefix("- ") for ln in lines))
        return text.rstrip(".") + ("; planrl --help lists every command" if '"subcommand"' in message else "")
    key, valid, owner = unknown
    leaf = key.rsplit(".", 1)[-1]
    hint = did_you_mean(leaf, valid) if owner else did_you_mean(key, valid)
    where = next((f" in {f}" for f in files if _sets(f, key)), "")
    return f"unknown option {key}{where}{f': {owner} takes no {leaf!r}' if owner else ''}{hint}"


def _unknown_option(message: str, parser: Any) -> tuple[str, list[str], str] | None:
    """``(full key, valid names, owning class or '')`` of the unknown option ``message`` reports, if any."""
    flat = re.search(r"does not accept option '([^']+)'", message) or re.search(
        r"unrecognized arguments: --?([^\s=]+)", message
    )
    if flat:
        return flat.group(1), [a.dest for a in getattr(parser, "_actions", [])], ""
    option = re.search(r"Option '([^']+)' is not accepted", message)
    classes = re.findall(r"Problem with given class_path '([^']+)'", message)
    if not (option and classes):
        return None
    keys = re.findall(r'Parser key "([^"]+)"', message)
    key = ".init_args.".join([*keys, option.group(1)]) if keys else option.group(1)
    return key, _init_options(classes[-1]), classes[-1].rsplit(".", 1)[-1]


def _init_options(class_path: str) -> list[str]:
    """The keyword options of ``class_path``'s constructor, with those its ``**kwargs`` pass to its bases."""
    module, _, name = class_path.rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return []
    names: list[str] = []
    for base in inspect.getmro(cls) if isinstance(cls, type) else ():
        if "__init__" in vars(base):
            params = inspect.signature(base.__init__).parameters.values()
            names += [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    return [n for n in dict.fromkeys(names) if n != "self"]


def _sets(path: Path, key: str) -> bool:
    """Whether the YAML file ``path`` sets the dotted ``key``."""
    node: Any = yaml.safe_load(path.read_text())
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True
