"""Named entries of one kind, in registration order: the pattern of the walking task's registries.

The named gaits (:mod:`alliance.walk.presets`) and the reflexes (:mod:`alliance.walk.reflexes`) are each one
:class:`Registry`: entries are added once (by the module that defines them), looked up by key with an error that
names the known keys, removed only by tests, and read through a read-only view.
"""

from __future__ import annotations

import types
from collections.abc import Callable, Mapping
from typing import Generic, TypeVar

from alliance.errors import ConfigError

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Entries of type ``kind`` by key, in registration order.

    Args:
        kind: The type every entry must be.
        key_of: An entry's key.
        taken: The error when a key is taken, with ``{key}`` for the key's repr.
        unknown: The error for a key no entry has, with ``{key}`` for its repr and ``{known}`` for the keys.

    Example:
        >>> numbers = Registry(int, str, "{key} is taken", "no {key}: only {known}")
        >>> numbers.add(7), dict(numbers.view)
        (7, {'7': 7})
        >>> numbers.get("8")
        Traceback (most recent call last):
        ...
        alliance.errors.ConfigError: no '8': only 7
    """

    def __init__(self, kind: type[T], key_of: Callable[[T], str], taken: str, unknown: str) -> None:
        self._kind, self._key_of, self._taken, self._unknown = kind, key_of, taken, unknown
        self._entries: dict[str, T] = {}
        #: The entries by key, in registration order (read-only: change it with :meth:`add` and :meth:`remove`).
        self.view: Mapping[str, T] = types.MappingProxyType(self._entries)

    def add(self, entry: T) -> T:
        """Add ``entry`` after the others and return it.

        Raises:
            ConfigError: If it is not of the registry's kind, or its key is taken.
        """
        if not isinstance(entry, self._kind):
            raise ConfigError(f"expected a {self._kind.__name__}, got {type(entry).__name__} {entry!r}")
        key = self._key_of(entry)
        if key in self._entries:
            raise ConfigError(self._taken.format(key=repr(key)))
        self._entries[key] = entry
        return entry

    def get(self, key: str) -> T:
        """The entry ``key``.

        Raises:
            ConfigError: If no entry has that key (the message names the known ones).
        """
        try:
            return self._entries[key]
        except (KeyError, TypeError):
            raise ConfigError(self._unknown.format(key=repr(key), known=", ".join(self._entries))) from None

    def remove(self, key: str) -> None:
        """Remove the entry ``key`` (for tests).

        Raises:
            ConfigError: If no entry has that key.
        """
        self.get(key)
        del self._entries[key]
