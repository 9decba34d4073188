"""Registries of pluggable parts by name (transports, plants, CPG sources), in python-can's style.

A `Registry` maps a name to where its implementation lives, as "package.module:attribute" text that
is imported only when the part is used, so listing the names (CLI choices, `--help`) imports
nothing heavy. Each entry also names its config schema (the pydantic model of its options, or None)
and a preflight check that refuses a config it cannot run with before any process starts.
Adding a part is one module plus one `register` line in the registry that owns it.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Callable

from common.errors import ConfigError, UsageError


@dataclass(frozen=True)
class Entry:
    name: str
    target: str                      # "package.module:attribute" of the implementation
    help: str = ""
    schema: type | None = None       # pydantic model of the entry's own config section, if it has one
    preflight: str | None = None     # "package.module:function", called with the Config; raises UsageError
    arg: str | None = None           # metavar of a value after "name:" on the command line (e.g. fmu:PATH) ...
    arg_key: str | None = None       # ... and the config key it sets (e.g. plant.fmu_path)
    implies: tuple[tuple[str, object], ...] = ()   # config values the entry needs (e.g. plant.ankles_driven)


def resolve(target: str) -> Any:
    """The object that "package.module:attribute" names (imported now)."""
    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    for part in filter(None, attr.split(".")):
        obj = getattr(obj, part)
    return obj


class Registry:
    """Named entries of one kind; `key` is the config key that selects one (e.g. "transport.kind")."""

    def __init__(self, kind: str, key: str):
        self.kind = kind
        self.key = key
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, target: str, *, help: str = "", schema: type | None = None,
                 preflight: str | None = None, arg: str | None = None, arg_key: str | None = None,
                 implies: dict | None = None) -> Entry:
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        if (arg is None) != (arg_key is None):
            raise ValueError(f"{self.kind} {name!r}: arg and arg_key go together")
        entry = Entry(name, target, help, schema, preflight, arg, arg_key, tuple((implies or {}).items()))
        self._entries[name] = entry
        return entry

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def metavar(self) -> str:
        """The choices as the CLI shows them, e.g. `mujoco|fmu:PATH`."""
        return "|".join(e.name + (f":{e.arg}" if e.arg else "") for e in self._entries.values())

    def entry(self, name: str, flag: str | None = None) -> Entry:
        """The entry `name`; a ConfigError naming the config key (or the command-line `flag` the name came
        from) and the allowed names when there is none."""
        try:
            return self._entries[name]
        except KeyError:
            where = flag if flag else f"config key '{self.key}' ="
            raise ConfigError(f"{where} {name!r}: allowed: {', '.join(self.names())}") from None

    def overrides(self, text: str, flag: str) -> dict[str, object]:
        """Config overrides for a command-line choice `name` or `name:ARG` (e.g. --plant fmu:PATH)."""
        name, sep, arg = text.partition(":")
        entry = self.entry(name, flag)
        if bool(sep) != (entry.arg is not None) or (sep and not arg):
            raise UsageError(f"{flag} {text!r}: allowed: {self.metavar()}")
        out: dict[str, object] = {self.key: name}
        if entry.arg_key is not None:
            out[entry.arg_key] = arg
        return out

    def load(self, name: str) -> Any:
        """The implementation registered as `name` (its module is imported now)."""
        return resolve(self.entry(name).target)

    def preflight(self, name: str, config: Any) -> None:
        """Run the entry's preflight on the config (UsageError / ConfigError when it cannot run)."""
        check = self.entry(name).preflight
        if check is not None:
            fn: Callable[[Any], None] = resolve(check)
            fn(config)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self):
        return iter(self._entries.values())
