"""Typed configuration: dataclasses built from dicts/YAML that reject unknown keys.

Every configurable part of visnav is a frozen or plain ``@dataclass``. :func:`from_dict`
builds one from a nested mapping, checking each key against the dataclass fields, so a typo
in a YAML file or a ``gymnasium.make`` kwarg fails loudly with the offending key in the message
instead of being silently ignored.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value or key is invalid. The message names the key."""


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _coerce(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: {value!r} is not one of {list(args)}")
        return value
    if _is_dataclass_type(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {value!r}")
        return from_dict(tp, value, prefix=where)
    if origin in (tuple,):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(args, value, strict=True)))
    if origin in (list,):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        return [_coerce(v, args[0], f"{where}[{i}]") if args else v for i, v in enumerate(value)]
    if origin in (dict,):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):  # NaN passes every range comparison; inf overflows what it scales
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def require_finite(obj: Any, prefix: str = "") -> None:
    """Check that every float field of dataclass ``obj``, nested dataclasses included, is finite.

    :func:`from_dict` already refuses NaN and inf; this covers dataclasses built directly in Python.

    Args:
        obj: a dataclass instance.
        prefix: dotted path of ``obj`` in error messages.

    Raises:
        ConfigError: naming the first NaN or infinite field (``robot.v_max: expected a finite number, got nan``).
    """
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        where = f"{prefix}.{f.name}" if prefix else f.name
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            require_finite(value, where)


def unknown_key_message(key: str, known: Iterable[str], prefix: str = "") -> str:
    """The one-line error for an unknown ``key``, suggesting the nearest ``known`` one.

    ``unknown config key 'learning_rat' (did you mean 'learning_rate'?)``; with ``prefix`` both names
    are dotted (``'env_kwargs.widht' (did you mean 'env_kwargs.width'?)``). Without a close match
    (:func:`difflib.get_close_matches`) the message lists the known keys instead.

    Args:
        key: the unknown key, without ``prefix``.
        known: the valid keys at that level.
        prefix: dotted path of the enclosing mapping ("" at the top level).
    """
    dotted = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: k)
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1)
    hint = f"did you mean '{dotted(close[0])}'?" if close else f"known: {', '.join(known)}"
    return f"unknown config key '{dotted(key)}' ({hint})"


def from_dict(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys.

    Args:
        cls: a dataclass type; nested dataclass fields are built recursively.
        data: the mapping (e.g. parsed YAML); ``None`` gives the defaults.
        prefix: dotted path used in error messages.

    Raises:
        ConfigError: for an unknown key (named in the message) or a value of the wrong type.
    """
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(unknown_key_message(str(key), fields, prefix))
    kwargs = {}
    for key, value in data.items():
        where = f"{prefix}.{key}" if prefix else key
        kwargs[key] = _coerce(value, hints[key], where)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{prefix or cls.__name__}: {exc}") from exc


def to_dict(obj: Any) -> Any:
    """A dataclass (possibly nested) as plain dicts/lists, ready for YAML/JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def replace(obj: T, **changes: Any) -> T:
    """``dataclasses.replace`` with the same unknown-key checking as :func:`from_dict`."""
    merged = to_dict(obj)
    for key in changes:
        if key not in merged:
            raise ConfigError(unknown_key_message(key, merged))
    merged.update(changes)
    return from_dict(type(obj), merged)


class _YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``5e-4`` (YAML 1.1 needs ``5.0e-4``)."""


_YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$"""),
    list("-+0123456789."),
)


def set_dotted(mapping: dict[str, Any], key: str, value: Any) -> None:
    """Sets ``key`` in ``mapping``; a dotted key reaches into nested mappings, made where missing
    (``env_kwargs.width`` → ``mapping["env_kwargs"]["width"]``)."""
    *parents, last = key.strip().split(".")
    for part in parents:
        mapping = mapping.setdefault(part, {})
    mapping[last] = value


def parse_yaml(text: str) -> Any:
    """Parse YAML safely (no object construction), reading ``5e-4`` as a number."""
    return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 - a SafeLoader subclass


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path`` with a clear error for missing or malformed files."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = parse_yaml(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}".splitlines()[0]) from exc
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at top level")
    return data
