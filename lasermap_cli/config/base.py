"""Loading stage configurations from YAML with errors that name the file and line."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from lasermap_cli.errors import ConfigError

__all__ = ["StageConfig", "load_config", "load_yaml_with_lines", "params_from"]

ConfigT = TypeVar("ConfigT", bound="StageConfig")
ModelT = TypeVar("ModelT", bound=BaseModel)
ParamsT = TypeVar("ParamsT")


class StageConfig(BaseModel):
    """Base of every stage's parameters: unknown keys are errors, values are validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)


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


def load_yaml_with_lines(
    path: str | os.PathLike[str], *, what: str = "configuration file"
) -> tuple[dict[str, Any], dict[tuple[str, ...], int]]:
    """Parse a YAML mapping and return it with the line number of every key path."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} not found: {path}")
    text = path.read_text()
    try:
        data = yaml.safe_load(text) or {}
        root = yaml.compose(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise ConfigError(
            f"{path}{where}: not valid YAML ({getattr(err, 'problem', err)})"
        ) from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of parameters, found {type(data).__name__}")
    lines: dict[tuple[str, ...], int] = {}
    if root is not None:
        _lines(root, (), lines)
    return data, lines


def _fields_at(model: type[BaseModel], loc: tuple[str, ...]) -> list[str]:
    """The field names of the (nested) model at ``loc`` (the enclosing model's when unknown)."""
    for part in loc:
        annotation = model.model_fields[part].annotation if part in model.model_fields else None
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            model = annotation
        else:
            break
    return list(model.model_fields)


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
            message = f"unknown {noun} '{key}' (known: {known})"
        else:
            message = f"'{key}': {first['msg'].removeprefix('Value error, ')}"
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
