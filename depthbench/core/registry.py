"""One generic registry for every kind of plug-in (datasets, methods).

Plug-ins are declared by name with the import path of the object that implements them, so that
listing names never imports a plug-in module (``depthbench list`` stays fast) and a broken
plug-in fails loudly when it is used, not silently when the registry is built::

    METHODS = Registry("method")
    METHODS.declare("selftune", "depthbench.methods.selftune:SelfTune", "SelfTune (the paper)")
    METHODS.get("selftune")        # imports depthbench.methods.selftune, returns SelfTune

Objects defined outside the package (a user's own method) are added with :meth:`add`, or with
:meth:`register` as a decorator. There is one source of truth per name: declaring or adding a
name twice raises :class:`~depthbench.core.errors.RegistryError`.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from depthbench.core.errors import RegistryError

T = TypeVar("T")

__all__ = ["Registry", "Entry"]


@dataclass
class Entry:
    """A registered name: where its object lives and a one-line summary."""

    name: str
    target: str | None
    summary: str
    status: str = "ready"  # "ready" or "planned"
    obj: Any = None

    @property
    def loaded(self) -> bool:
        return self.obj is not None


class Registry(Generic[T]):
    """Name → plug-in object, with lazy imports and helpful errors.

    Args:
        kind: what the registry holds, singular ("dataset", "method"); used in messages.
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}

    # -- registration -------------------------------------------------------------------------
    def declare(self, name: str, target: str, summary: str = "", *, status: str = "ready") -> None:
        """Register ``name`` to be imported from ``target`` ("package.module:attribute") on use.

        ``status="planned"`` lists a name that is not built yet: :meth:`get` then raises a
        :class:`~depthbench.core.errors.NotBuiltError`.
        """
        if ":" not in target:
            raise RegistryError(f"{self.kind} {name!r}: target must be 'module:attribute', got {target!r}")
        self._insert(Entry(name, target, summary, status))

    def add(self, name: str, obj: T, summary: str = "") -> T:
        """Register an object that is already imported (e.g. a user's own plug-in)."""
        self._insert(Entry(name, None, summary or (obj.__doc__ or "").strip().split("\n")[0], obj=obj))
        return obj

    def register(self, name: str, summary: str = "") -> Callable[[T], T]:
        """Decorator form of :meth:`add`."""

        def wrap(obj: T) -> T:
            return self.add(name, obj, summary)

        return wrap

    def _insert(self, entry: Entry) -> None:
        if not entry.name or entry.name != entry.name.strip():
            raise RegistryError(f"{self.kind} name {entry.name!r} is empty or has surrounding spaces")
        if entry.name in self._entries:
            raise RegistryError(f"{self.kind} {entry.name!r} is already registered")
        self._entries[entry.name] = entry

    # -- lookup -------------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Registered names in registration order (imports nothing)."""
        return list(self._entries)

    def entries(self) -> list[Entry]:
        """The entries in registration order (imports nothing)."""
        return list(self._entries.values())

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def entry(self, name: str) -> Entry:
        """The entry of ``name``; an unknown name raises an error listing the known ones."""
        try:
            return self._entries[name]
        except KeyError:
            known = ", ".join(self._entries) or "none"
            close = difflib.get_close_matches(name, list(self._entries), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise RegistryError(f"unknown {self.kind} {name!r}{hint}; known: {known}") from None

    def get(self, name: str) -> T:
        """The object registered as ``name``, importing its module on first use."""
        from depthbench.core.errors import NotBuiltError

        entry = self.entry(name)
        if entry.status == "planned":
            raise NotBuiltError(f"{self.kind} {name!r} is planned but not built yet")
        if entry.obj is None:
            module_name, _, attr = entry.target.partition(":")
            module = importlib.import_module(module_name)
            try:
                entry.obj = getattr(module, attr)
            except AttributeError:
                raise RegistryError(
                    f"{self.kind} {name!r}: module {module_name} has no attribute {attr!r}"
                ) from None
        return entry.obj
