"""Loading stage configurations from YAML with errors that name the file and line."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from lasermap_cli.errors import ConfigError

__all__ = ["StageConfig", "load_config", "load_yaml_with_lines", "params_from", "quoted"]

ConfigT = TypeVar("ConfigT", bound="StageConfig")
ModelT = TypeVar("ModelT", bound=BaseModel)
ParamsT = TypeVar("ParamsT")


class StageConfig(BaseModel):
    """Base of every stage's parameters: unknown keys are errors, values are validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    def extra_inputs(self) -> tuple[str, ...]:
        """Files in the survey folder these parameters add to the stage's inputs."""
        return ()

    def extra_outputs(self) -> tuple[str, ...]:
        """Files in the survey folder these parameters add to the stage's outputs."""
        return ()


def params_from(
    config: BaseModel, params: type[ParamsT], *, prefix: str = "", **overrides: Any
) -> ParamsT:
    """The algorithm's parameters (a frozen dataclass) from the same-named fields of ``config``.

    The one way a stage hands its configuration to an algorithm: algorithms take a small typed
    parameters dataclass and never see the pydantic model; the stage's own fields (output
    resolution, figure sizes) stay with the stage. A field ``f`` is taken from ``prefix + f``
    when the config has it (``dynamic_voxel`` → ``voxel``), else from ``f``, unless
    ``overrides`` names it. Every field of ``params`` must be found, so a parameter renamed on
    one side fails loudly here instead of silently keeping its default.
    """
    if not dataclasses.is_dataclass(params):
        raise TypeError(f"{params.__name__} is not a dataclass")
    names = [f.name for f in dataclasses.fields(params)]
    fields = type(config).model_fields
    values: dict[str, Any] = {}
    missing: list[str] = []
    for name in names:
        if name in overrides:
            values[name] = overrides[name]
        elif prefix and prefix + name in fields:
            values[name] = getattr(config, prefix + name)
        elif name in fields:
            values[name] = getattr(config, name)
        else:
            missing.append(name)
    if missing:
        raise TypeError(f"{type(config).__name__} lacks {', '.join(missing)} of {params.__name__}")
    unknown = set(overrides) - set(names)
    if unknown:
        raise TypeError(f"{params.__name__} has no field {', '.join(sorted(unknown))}")
    return params(**values)


def _lines(node: yaml.Node, prefix: tuple[str, ...], out: dict[tuple[str, ...], int]) -> None:
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = (*prefix, str(key_node.value))
            out[key] = key_node.start_mark.line + 1
            _lines(value_node, key, out)


def _yaml_problem(err: yaml.YAMLError, text: str) -> str:
    """``:LINE: not valid YAML (problem)`` on one line, for any error PyYAML raises."""
    if isinstance(err, yaml.reader.ReaderError):  # a character YAML does not allow
        char = (
            err.character if isinstance(err.character, int) else ord(str(err.character)[:1] or "?")
        )
        line = text.count("\n", 0, err.position) + 1
        return f":{line}: not valid YAML (character #x{char:04x} is not allowed)"
    mark = getattr(err, "problem_mark", None)
    where = f":{mark.line + 1}" if mark is not None else ""
    problem = " ".join(str(getattr(err, "problem", None) or err).split())
    return f"{where}: not valid YAML ({problem})"


def load_yaml_with_lines(
    path: str | os.PathLike[str], *, what: str = "configuration file"
) -> tuple[dict[str, Any], dict[tuple[str, ...], int]]:
    """Parse a YAML mapping and return it with the line number of every key path."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{path}: not a text file (byte {err.start} is not UTF-8: {err.reason})"
        ) from err
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}") from err
    lines: dict[tuple[str, ...], int] = {}
    try:
        data = yaml.safe_load(text) or {}
        root = yaml.compose(text)
        if root is not None:
            _lines(root, (), lines)
        if isinstance(data, dict):
            _names_only(data, (), path, lines)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}{_yaml_problem(err, text)}") from err
    except ValueError as err:  # a well-formed scalar PyYAML cannot build: 2024-13-45 as a date
        raise ConfigError(f"{path}: not valid YAML ({err})") from err
    except RecursionError as err:
        raise ConfigError(f"{path}: not valid YAML (nested too deeply)") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of parameters, found {type(data).__name__}")
    return data, lines


def _names_only(
    value: Any,
    prefix: tuple[str, ...],
    path: Path,
    lines: dict[tuple[str, ...], int],
    seen: set[int] | None = None,
) -> None:
    """`ConfigError` at the first mapping key that is not a string: every key of a lasermap
    file (parameter, stage, sensor role) is a name. A node that YAML aliases share is visited
    once (``seen``), so nested aliases cost no more than the text that wrote them."""
    if not isinstance(value, (dict, list)):
        return
    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, dict):
        for key, item in value.items():
            where = (*prefix, str(key))
            if not isinstance(key, str):
                line = lines.get(where)
                inside = f" in '{'.'.join(prefix)}'" if prefix else ""
                raise ConfigError(
                    f"{path}{f':{line}' if line else ''}: key {key!r}{inside} is not a name"
                )
            _names_only(item, where, path, lines, seen)
    else:
        for item in value:
            _names_only(item, prefix, path, lines, seen)


def _fields_at(model: type[BaseModel], loc: tuple[str, ...]) -> list[str]:
    """The field names of the (nested) model at ``loc`` (the enclosing model's when unknown)."""
    for part in loc:
        annotation = model.model_fields[part].annotation if part in model.model_fields else None
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            model = annotation
        else:
            break
    return list(model.model_fields)


def quoted(name: str) -> str:
    """``'name'`` for a message; a name with line breaks or other unprintable characters is
    shown escaped (``'a\\nb'``), so that the message stays one line."""
    return f"'{name}'" if name.isprintable() else repr(name)


def validate(
    model: type[ModelT],
    data: dict[str, Any],
    *,
    source: str,
    lines: dict[tuple[str, ...], int] | None = None,
    prefix: tuple[str, ...] = (),
    noun: str = "parameter",
) -> ModelT:
    """Validate ``data`` against ``model``; the first problem becomes a one-line `ConfigError`
    naming the source, the line (when ``lines`` has it) and the key."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = tuple(str(p) for p in first["loc"])
        key = ".".join((*prefix, *loc)) or "(root)"
        line = (lines or {}).get((*prefix, *loc))
        where = f"{source}:{line}" if line else source
        if first["type"] == "extra_forbidden":
            known = ", ".join(sorted(_fields_at(model, loc[:-1])))
            message = f"unknown {noun} {quoted(key)} (known: {known})"
        else:
            problem = " ".join(first["msg"].removeprefix("Value error, ").split())
            message = f"{quoted(key)}: {problem}"
        raise ConfigError(f"{where}: {message}") from err


def load_config(
    model: type[ConfigT], path: str | os.PathLike[str] | None = None, **overrides: Any
) -> ConfigT:
    """Defaults of ``model``, overridden by the keys a YAML file names, then by ``overrides``."""
    data: dict[str, Any] = {}
    lines: dict[tuple[str, ...], int] = {}
    source = "defaults"
    if path is not None:
        data, lines = load_yaml_with_lines(path)
        source = str(path)
    given = {k: v for k, v in overrides.items() if v is not None}
    if not given:
        return validate(model, data, source=source, lines=lines)
    validate(model, data, source=source, lines=lines)  # the file's own mistakes name the file
    return validate(model, {**data, **given}, source="command-line option", lines={})
