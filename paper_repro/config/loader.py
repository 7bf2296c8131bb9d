"""Reading ``experiments/*.toml``: the ``base = "..."`` inheritance chain, ``--set`` overrides, and the build.

A profile names its parent with ``base = "base.toml"`` (relative to itself); tables merge key by key, arrays and
scalars replace, and ``[splits]`` (a named collection) replaces the parent's as a whole. The merged tables are
built into the dataclasses of :mod:`paper_repro.config.schema`, each value checked by
:mod:`paper_repro.config.rules` on the way.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

from paper_repro.config.added import fill_added_keys
from paper_repro.config.dump import RESOLVED_MARK
from paper_repro.config.removed import drop_removed_keys
from paper_repro.config.rules import check_array, check_experiment, check_value, choice
from paper_repro.config.schema import INTERNAL, ExperimentConfig
from paper_repro.errors import ConfigError

# Named collections replace their parent's as a whole: a profile that defines [splits.x] means "these
# splits", not "the parent's splits plus x".
REPLACED_TABLES = ("splits",)


def _merge(base: dict, override: dict, top: bool = True) -> dict:
    out = dict(base)
    for key, value in override.items():
        if top and key in REPLACED_TABLES:
            out[key] = value
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, top=False)
        else:
            out[key] = value
    return out


MAX_INHERITANCE_DEPTH = 32  # base = "..." links in one chain (the kit's profiles have one): deeper is a mistake


def _read_toml(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    path = path.resolve()
    if path in seen:
        raise ConfigError(path, f"inheritance cycle: {' -> '.join(str(p) for p in (*seen, path))}")
    if len(seen) >= MAX_INHERITANCE_DEPTH:
        raise ConfigError(
            seen[0],
            f"inheritance chain deeper than {MAX_INHERITANCE_DEPTH} configs (base = ... reaches {path}); "
            "expected a short chain of profiles",
        )
    if path.exists() and not path.is_dir() and not path.is_file():  # a FIFO or device would block the read
        raise ConfigError(path, "expected a regular file (a FIFO, socket or device cannot be an experiment config)")
    try:
        text = path.read_bytes().decode()
        data = tomllib.loads(text)
    except FileNotFoundError:
        raise ConfigError(path, "experiment config not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "expected an experiment config file, found a folder") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, f"not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(path, f"not a UTF-8 text file (byte {e.start}: {e.reason}); expected a TOML file") from None
    except PermissionError:
        raise ConfigError(path, "cannot be read (permission denied)") from None
    # A key of a removed network variant is refused, but a resolved config a run wrote before the removal loads
    # where the variant was off (paper_repro.config.removed), and one written before a key existed loads with the
    # value its run had (paper_repro.config.added); a profile that leaves a key out is refused at the build.
    resolved = text.startswith(RESOLVED_MARK)
    data = fill_added_keys(drop_removed_keys(data, path, resolved=resolved), resolved=resolved)
    parent = data.pop("base", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(path, f"'base' must be a file name string. Received: {parent!r}")
    return _merge(_read_toml(path.parent / parent, (*seen, path)), data)


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is Literal:
        return "str"
    return getattr(tp, "__name__", str(tp))


def _build(tp: Any, value: Any, key: str, path: Path) -> Any:
    """Convert a TOML value to ``tp``, checking types; ``key`` is the dotted name for messages."""
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(path, f"{key} must be a table. Received: {value!r}")
        return _build_dataclass(tp, value, key, path)
    if origin is dict:
        _, value_type = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(path, f"{key} must be a table. Received: {value!r}")
        return {k: _build(value_type, v, f"{key}.{k}", path) for k, v in value.items()}
    if origin is tuple:
        (item_type, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(path, f"{key} must be an array. Received: {value!r}")
        items = tuple(_build(item_type, v, f"{key}[{i}]", path) for i, v in enumerate(value))
        return check_array(items, key, path)
    if origin in (types.UnionType, typing.Union):
        options = typing.get_args(tp)
        if value is None or (isinstance(value, str) and value == "" and type(None) in options):
            return None
        inner = [o for o in options if o is not type(None)]
        return _build(inner[0], value, key, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(path, f"{key} must be a number. Received: {value!r}")
        return check_value(float(value), key, path)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"{key} must be an integer. Received: {value!r}")
        return check_value(value, key, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"{key} must be true or false. Received: {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"{key} must be a string. Received: {value!r}")
        return check_value(value, key, path)
    if origin is Literal:
        choices = typing.get_args(tp)
        if not isinstance(value, str):
            raise ConfigError(path, f"{key} must be a string. Received: {value!r}")
        if value not in choices:
            raise ConfigError(path, f"{key} must be {choice(*choices).expected}. Received: {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"config schema type {tp!r} at {key} is not supported")


def _build_dataclass(cls: type, data: dict, prefix: str, path: Path) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get(INTERNAL)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            path,
            f"unknown key {where}{unknown[0]!r}; expected one of: {', '.join(sorted(fields))}",
        )
    kwargs = {}
    for name, field in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if field.default is not dataclasses.MISSING or field.default_factory is not dataclasses.MISSING:
                continue
            raise ConfigError(path, f"missing key {key!r} ({_type_name(hints[name])})")
        kwargs[name] = _build(hints[name], data[name], key, path)
    return cls(**kwargs)


def parse_override(text: str) -> tuple[list[str], Any]:
    """``section.key=value`` (value in TOML syntax; bare words are strings) -> (dotted key, value)."""
    if "=" not in text:
        raise ConfigError("--set", f"expected section.key=value. Received: {text!r}")
    key, raw = text.split("=", 1)
    raw = raw.strip()
    try:
        parsed = tomllib.loads(f"v = {raw}")
        one_value = set(parsed) == {"v"}  # "2\nx = 3" parses as v = 2 and would drop the rest
    except tomllib.TOMLDecodeError:
        parsed = {"v": raw}  # a bare word: a string, on one line
        one_value = "\n" not in raw and "\r" not in raw
    if not one_value:
        raise ConfigError(
            "--set", f"expected one value after {key.strip()}= (a line break ends it). Received: {text!r}"
        )
    return key.strip().split("."), parsed["v"]


def load_experiment(path: str | os.PathLike, overrides: typing.Sequence[str] = ()) -> ExperimentConfig:
    """Read ``path`` with its inheritance chain and ``--set`` overrides into an :class:`ExperimentConfig`."""
    path = Path(path)
    data = _read_toml(path)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(path, f"--set {text}: {k} is not a table")
        node[keys[-1]] = value
    data.setdefault("name", path.stem)
    try:
        for text in overrides:  # a removed key is refused from the command line too
            keys, value = parse_override(text)
            if len(keys) == 2:
                drop_removed_keys({keys[0]: {keys[1]: value}}, path, resolved=False)
        config = check_experiment(_build_dataclass(ExperimentConfig, data, "", path), path)
        return dataclasses.replace(config, path=path)
    except ConfigError as e:
        for text in overrides:  # a bad value that came from the command line: say so
            key = text.split("=", 1)[0].strip()
            if re.match(rf"{re.escape(key)}([ .\[]|$)", e.detail):
                raise ConfigError(path, f"{e.detail} (given by --set {text})") from None
        raise
