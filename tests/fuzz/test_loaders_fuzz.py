"""Fuzzing the YAML loaders: rig files (`read_rig`, `rig_from_dict`), stage configs
(`load_config`), pipelines (`load_pipeline`) and ``--set`` assignments (`parse_overrides`).

Property: any document, text or byte string gives a result or a `ConfigError` (one line),
never another exception. Inputs: random YAML-like values, rig and config documents whose
keys are the real ones (and typos) with hostile values, the shipped files with characters
flipped, cut or inserted, and random bytes.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from lasermap_cli.config.base import StageConfig, load_config
from lasermap_cli.config.calibrate import CalibrateConfig
from lasermap_cli.config.export import ExportConfig
from lasermap_cli.config.gating import GatingConfig
from lasermap_cli.config.refine import RefineConfig
from lasermap_cli.config.slam2d import Slam2dConfig
from lasermap_cli.config.unwind import UnwindConfig
from lasermap_cli.errors import ConfigError
from lasermap_cli.io.rig import SENSOR_ROLES, Rig, read_rig, rig_from_dict
from lasermap_cli.pipeline import load_pipeline, parse_overrides
from tests.fuzz._support import fuzz_settings, result_or_domain_error

ROOT = Path(__file__).resolve().parents[2]
MODELS: list[type[StageConfig]] = [
    CalibrateConfig,
    ExportConfig,
    GatingConfig,
    RefineConfig,
    Slam2dConfig,
    UnwindConfig,
]
SHIPPED = sorted(
    [
        *ROOT.glob("configs/*.yaml"),
        *ROOT.glob("configs/rigs/*.yaml"),
        *ROOT.glob("pipelines/*.yaml"),
    ]
)
RIG_KEYS = [
    "frame",
    "topic",
    "translation",
    "rotation_rpy_deg",
    "time_offset",
    "moving_frame",
    "laser_frame",
    "laser_translation",
    "laser_rotation_rpy_deg",
    "motion",
    "joint",
    "joint_topic",
    "joint_axis",
    "calibrate",
    "translaton",  # typos are refused
    "tme_offset",
]

# YAML scalars that are hard on a loader: dates PyYAML cannot build, huge integers, specials
TRICKY_SCALARS = [
    "2024-13-45",
    "2024-02-30",
    "2001-12-14t21:59:43.10-05:00",
    "1e400",
    "-.inf",
    ".nan",
    "0x1F",
    "0o777",
    "1_000",
    "~",
    "auto",
    "yes",
    "!!binary aGk=",
    "*alias",
    "&a [1]",
    "<<: 1",
    "{a: 1",
    "[",
    "'",
    "\t",
    "\x00",
    "\ufeff",
]
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from([10**400, -(10**400), 2**63, -(2**63) - 1]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.sampled_from(TRICKY_SCALARS),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(st.text(max_size=6), st.integers(-2, 2)), inner, max_size=4),
    ),
    max_leaves=10,
)
NUMBERS = st.one_of(
    st.floats(-10, 10),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([10**400, 0, True, "1.5", "x", None]),
)
TRIPLES = st.one_of(st.lists(NUMBERS, min_size=0, max_size=4), NUMBERS)


@pytest.fixture(scope="module")
def folder() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="lasermap-fuzz-") as tmp:
        yield Path(tmp)


def _write(folder: Path, content: str | bytes, name: str = "fuzz.yaml") -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    return path


def _dump(doc: Any) -> str:
    return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)


@st.composite
def _mutated_text(draw: st.DrawFn, text: str) -> str:
    """``text`` with a few characters replaced, cut or inserted (YAML punctuation favoured)."""
    chars = list(text)
    for _ in range(draw(st.integers(1, 5))):
        if not chars:
            break
        i = draw(st.integers(0, len(chars) - 1))
        op = draw(st.sampled_from(["replace", "cut", "insert", "truncate"]))
        piece = draw(
            st.one_of(
                st.sampled_from(list(":-[]{},#&*!|>'\"%@`\t\n ") + TRICKY_SCALARS),
                st.text(max_size=3),
            )
        )
        if op == "replace":
            chars[i] = piece
        elif op == "cut":
            del chars[i : i + draw(st.integers(1, 20))]
        elif op == "insert":
            chars.insert(i, piece)
        else:
            del chars[i:]
    return "".join(chars)


@st.composite
def _yaml_content(draw: st.DrawFn, documents: st.SearchStrategy[Any]) -> str | bytes:
    """A file's content: a dumped document, a mutated shipped file, random text or bytes."""
    kind = draw(st.sampled_from(["document", "document", "shipped", "text", "bytes"]))
    if kind == "document":
        return _dump(draw(documents))
    if kind == "shipped":
        return draw(_mutated_text(draw(st.sampled_from(SHIPPED)).read_text()))
    if kind == "text":
        return draw(
            st.lists(
                st.one_of(
                    st.sampled_from([*TRICKY_SCALARS, ": ", "\n", "- ", "  "]), st.text(max_size=4)
                ),
                max_size=12,
            ).map("".join)
        )
    return draw(st.binary(max_size=64))


# ---------------------------------------------------------------------------- rigs


@st.composite
def _rig_documents(draw: st.DrawFn) -> Any:
    """Rig documents with the real structure (and its typos) and hostile values."""
    if draw(st.integers(0, 9)) == 0:
        return draw(VALUES)
    sensors: dict[Any, Any] = {}
    for role in draw(st.lists(st.sampled_from([*SENSOR_ROLES, "sensor", "lidar", 3]), max_size=3)):
        entry: dict[str, Any] = {}
        for key in draw(st.lists(st.sampled_from(RIG_KEYS), max_size=6)):
            if "translation" in key or "rotation" in key or key == "joint_axis":
                entry[key] = draw(TRIPLES)
            elif key == "time_offset":
                entry[key] = draw(NUMBERS)
            elif key == "calibrate":
                entry[key] = draw(
                    st.lists(st.sampled_from(["mount", "laser", "both", 1]), max_size=3)
                )
            elif key == "motion":
                entry[key] = draw(st.sampled_from(["auto", "tf", "joint", "none", 0]))
            else:
                entry[key] = draw(st.one_of(st.text(max_size=6), SCALARS))
        sensors[role] = entry if draw(st.integers(0, 9)) else draw(VALUES)
    doc: dict[Any, Any] = {"sensors": sensors}
    if draw(st.booleans()):
        doc["base_frame"] = draw(st.one_of(st.text(max_size=6), SCALARS))
    if draw(st.integers(0, 5)) == 0:
        doc[draw(st.sampled_from(["sensor", "base", 1]))] = draw(VALUES)
    return doc


def _check_rig(rig: Rig) -> None:
    """What a loaded rig promises: finite extrinsics, a unit joint axis, known links."""
    for mount in rig.sensors.values():
        assert all(math.isfinite(v) for v in (*mount.translation, *mount.rotation_rpy_deg))
        assert -60.0 <= mount.time_offset <= 60.0
        if mount.actuation is not None and mount.actuation.joint_axis is not None:
            assert math.isclose(math.hypot(*mount.actuation.joint_axis), 1.0, rel_tol=1e-9)


@fuzz_settings(700)
@given(doc=_rig_documents())
def test_rig_from_dict_gives_a_rig_or_config_error(doc: Any) -> None:
    out = result_or_domain_error(lambda: rig_from_dict(doc, source="fuzz.yaml"))
    assert isinstance(out, (Rig, ConfigError))
    if isinstance(out, Rig):
        _check_rig(out)


@fuzz_settings(400)
@given(content=_yaml_content(_rig_documents()))
def test_read_rig_gives_a_rig_or_config_error(folder: Path, content: str | bytes) -> None:
    path = _write(folder, content)
    out = result_or_domain_error(lambda: read_rig(path))
    assert isinstance(out, (Rig, ConfigError))
    if isinstance(out, Rig):
        _check_rig(out)


# ---------------------------------------------------------------------------- stage configs


@st.composite
def _config_documents(draw: st.DrawFn, model: type[StageConfig]) -> Any:
    """Config documents naming the model's fields (and a few unknown keys) with any values."""
    if draw(st.integers(0, 9)) == 0:
        return draw(VALUES)
    names = sorted(model.model_fields)
    keys = draw(
        st.lists(st.one_of(st.sampled_from(names), st.sampled_from(["sigma", "x", 1])), max_size=5)
    )
    return {k: draw(st.one_of(VALUES, NUMBERS, TRIPLES)) for k in keys}


@fuzz_settings(700)
@given(data=st.data(), model=st.sampled_from(MODELS))
def test_load_config_gives_a_config_or_config_error(
    folder: Path, data: st.DataObject, model: type[StageConfig]
) -> None:
    path = _write(folder, data.draw(_yaml_content(_config_documents(model))))
    out = result_or_domain_error(lambda: load_config(model, path))
    assert isinstance(out, (model, ConfigError))


# ---------------------------------------------------------------------------- pipelines


@st.composite
def _pipeline_documents(draw: st.DrawFn) -> Any:
    stages = {
        name: draw(st.one_of(st.none(), _config_documents(model)))
        for name, model in draw(
            st.lists(
                st.sampled_from(
                    [
                        ("slam2d", Slam2dConfig),
                        ("unwind", UnwindConfig),
                        ("calibrate", CalibrateConfig),
                        ("refine", RefineConfig),
                        ("export", ExportConfig),
                        ("mapping", Slam2dConfig),
                    ]
                ),
                max_size=4,
            )
        )
    }
    doc: dict[Any, Any] = {"stages": stages if draw(st.integers(0, 9)) else draw(VALUES)}
    if draw(st.booleans()):
        doc["gating"] = draw(st.one_of(_config_documents(GatingConfig), VALUES))
    if draw(st.booleans()):
        doc["description"] = draw(SCALARS)
    if draw(st.integers(0, 5)) == 0:
        doc[draw(st.sampled_from(["stage", 1, None]))] = draw(VALUES)
    return doc


def _assignments() -> st.SearchStrategy[list[str]]:
    value = st.one_of(
        st.sampled_from(TRICKY_SCALARS), st.text(max_size=8), NUMBERS.map(str), VALUES.map(_flow)
    )
    key = st.one_of(
        st.sampled_from(
            ["slam2d.cell_size", "gating.max_range", "refine.gait_step_hz", "export.crop"]
        ),
        st.text(max_size=10),
    )
    dates = st.sampled_from(["2024-13-45", "1999-02-30", "2024-1-1"])  # PyYAML: ValueError
    return st.lists(
        st.tuples(key, st.sampled_from(["=", "", "==", " = "]), st.one_of(value, dates)).map(
            "".join
        ),
        max_size=3,
    )


def _flow(value: Any) -> str:
    return (
        yaml.safe_dump(value, default_flow_style=True, width=10**6)
        .strip()
        .removesuffix("...")
        .strip()
    )


@fuzz_settings(400)
@given(content=_yaml_content(_pipeline_documents()), assignments=_assignments())
def test_load_pipeline_gives_a_pipeline_or_config_error(
    folder: Path, content: str | bytes, assignments: list[str]
) -> None:
    path = _write(folder, content, name="fuzz_pipeline.yaml")

    def load() -> Any:
        return load_pipeline(path, parse_overrides(assignments))

    out = result_or_domain_error(load)
    assert isinstance(out, ConfigError) or out.stages


def test_parse_overrides_impossible_date_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        parse_overrides(["slam2d.cell_size=2024-13-45"])


def test_parse_overrides_deep_nesting_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        parse_overrides(["slam2d.cell_size=" + "[" * 5000 + "]" * 5000])


# ---------------------------------------------------------------------------- regressions


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\xff\xfe base_frame: x\n", "not a text file"),
        (
            "sensors:\n  profiler: {frame: a, translation: [1" + "0" * 400 + ", 0, 0]}\n",
            "three numbers",
        ),
        ("base_frame: 2024-13-45\n", "not valid YAML"),
        ("sensors: " + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
        ("1: a\nsensors: {}\n", "key 1 is not a name"),
    ],
)
def test_rig_file_regressions(folder: Path, content: str | bytes, message: str) -> None:
    path = _write(folder, content, name="regression_rig.yaml")
    with pytest.raises(ConfigError, match=message):
        read_rig(path)


def test_joint_axis_of_huge_components_is_normalised() -> None:
    rig = rig_from_dict({"sensors": {"actuated": {"frame": "m", "joint_axis": [1e200, 1e200, 0]}}})
    axis = rig.sensors["actuated"].actuation.joint_axis  # type: ignore[union-attr]
    assert axis == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0.0))


def test_refine_gait_step_of_a_huge_integer_is_a_config_error(folder: Path) -> None:
    path = _write(folder, "gait_step_hz: 1" + "0" * 400 + "\n", name="refine.yaml")
    with pytest.raises(ConfigError, match="gait_step_hz"):
        load_config(RefineConfig, path)


def test_pipeline_with_a_number_as_key_is_a_config_error(folder: Path) -> None:
    path = _write(folder, "1: x\nfoo: y\nstages: {slam2d: {}}\n", name="pipeline_keys.yaml")
    with pytest.raises(ConfigError, match=r":1: key 1 is not a name"):
        load_pipeline(path)


def test_pipeline_with_a_number_as_stage_name_and_a_set_is_a_config_error(folder: Path) -> None:
    path = _write(folder, "stages:\n  0: null\n", name="pipeline_stage_key.yaml")
    with pytest.raises(ConfigError, match=r":2: key 0 in 'stages' is not a name"):
        load_pipeline(path, parse_overrides(["slam2d.cell_size=0.05"]))


def test_yaml_control_character_is_one_line(folder: Path) -> None:
    path = _write(folder, "a: 1\n\x08b: 2\n", name="control.yaml")
    with pytest.raises(
        ConfigError, match=r"control.yaml:2: not valid YAML \(character #x0008 is not allowed\)$"
    ):
        load_config(Slam2dConfig, path)


def test_nested_aliases_are_walked_once(folder: Path) -> None:
    # ten levels of ten aliases each: 10^11 leaves if every alias were followed anew
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 11)]
    lines.append("sensors: {profiler: {frame: p, topic: *a10}}")
    path = _write(folder, "\n".join(lines) + "\n", name="aliases.yaml")
    with pytest.raises(ConfigError, match="unknown key 'a0'"):
        read_rig(path)
