"""Configuration: frozen dataclasses, YAML presets and command-line overrides.

A config class is a frozen dataclass whose fields have defaults; that class is the single home
of the defaults. Values are layered defaults < YAML preset < ``key=value`` overrides, nested
dataclasses are addressed with dots (``loss.w_photo=1.0``), and unknown keys are rejected with
the list of known ones. A list field also takes a comma-separated string
(``data.train=V1_01_easy,V1_02_medium``). :func:`save_config` writes the effective config beside
a result.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from depthbench.core.errors import ConfigError
from depthbench.core.io import write_text_atomic

C = TypeVar("C")

__all__ = ["from_dict", "to_dict", "parse_overrides", "merge", "load_config", "save_config", "read_yaml",
           "preset_path"]


def read_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping; a missing file or a non-mapping is a :class:`ConfigError`."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (UTF-8 expected)") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:  # e.g. the date 2001-02-30
        raise ConfigError(f"{path}: not valid YAML (a value cannot be read: {exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of config keys, got {type(data).__name__}")
    return data


def parse_overrides(overrides: list[str] | tuple[str, ...]) -> dict:
    """Turn ``["a.b=1", "c=[1, 2]"]`` into a nested dict; values are parsed as YAML scalars/lists."""
    out: dict = {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"override {item!r}: expected key=value")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError):
            value = raw  # not YAML (or a value YAML cannot build, e.g. 2001-02-30): the text itself
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {part!r} is not a group")
        node[parts[-1]] = value
    return out


def merge(base: dict, update: dict, *, clear_empty: bool = True) -> dict:
    """Recursive dict merge; ``update`` wins. With ``clear_empty``, an empty mapping in
    ``update`` replaces the mapping it meets (``--set student.args={}`` clears them) instead of
    merging into it."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and (value or not clear_empty):
            out[key] = merge(out[key], value, clear_empty=clear_empty)
        else:
            out[key] = value
    return out


def from_dict(cls: type[C], data: dict, *, where: str = "config") -> C:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys and bad types raise."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp) and isinstance(value, dict):
            # a partial mapping overrides the field's own default, not the nested class's defaults
            default = _field_default(fields[name])
            if default is not None:
                value = merge(to_dict(default), value, clear_empty=False)
        kwargs[name] = _coerce(tp, value, f"{where}.{name}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value):
            return value
        return from_dict(tp, value or {}, where=where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(repr, args))}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = _split_list(value, args)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where) for v in value)
        if origin is tuple and args:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, where) for a, v in zip(args, value))
        inner = args[0] if args else Any
        return origin(_coerce(inner, v, where) for v in value)
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, str):  # YAML 1.1 reads "3e-4" (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def _split_list(text: str, args: tuple) -> list:
    """``"A,B"`` -> ``["A", "B"]`` for a list field (``""`` -> ``[]``); parts of a list of numbers
    or booleans are read as YAML scalars, parts of a list of strings stay strings."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if args and all(a is str for a in args if a is not Ellipsis):
        return parts
    out = []
    for p in parts:
        try:
            out.append(yaml.safe_load(p))
        except yaml.YAMLError:
            out.append(p)
    return out


def to_dict(obj: Any) -> Any:
    """A config dataclass as plain YAML-safe data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def preset_path(preset: str | os.PathLike, preset_dir: str | os.PathLike | None = None) -> Path:
    """The YAML file of a preset: a path, or a name looked up as ``<preset_dir>/<name>.yaml``
    (an unknown name raises a :class:`ConfigError` listing the known ones)."""
    path = Path(preset)
    if not path.suffix and preset_dir is not None:
        path = Path(preset_dir) / f"{preset}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in Path(preset_dir).glob("*.yaml"))
            raise ConfigError(f"unknown preset {str(preset)!r}; known: {', '.join(known) or 'none'}")
    return path


def load_config(
    cls: type[C],
    *,
    preset: str | os.PathLike | None = None,
    preset_dir: str | os.PathLike | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    base: dict | None = None,
) -> C:
    """Defaults < ``base`` < YAML preset < overrides, validated into ``cls``.

    ``preset`` is either a path to a YAML file or a name looked up as ``<preset_dir>/<name>.yaml``.
    """
    data: dict = dict(base or {})
    if preset is not None:
        data = merge(data, read_yaml(preset_path(preset, preset_dir)))
    data = merge(data, parse_overrides(list(overrides)))
    return from_dict(cls, data, where=cls.__name__)


def save_config(obj: Any, path: str | os.PathLike) -> None:
    """Write the effective config (a dataclass or a dict) as YAML, atomically."""
    data = to_dict(obj)
    write_text_atomic(path, yaml.safe_dump(data, sort_keys=False))
