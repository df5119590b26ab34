"""The settings schema is the single source of truth: check it is complete and consistent."""

import math

import pytest

from vaopp_addon.core.settings import (
    PARAMS,
    PRESET_LABELS,
    PRESETS,
    SAMPLE_COUNTS,
    SCHEMA,
    Settings,
    SettingsError,
)

KINDS = {"float", "int", "bool", "enum", "color"}


@pytest.mark.parametrize("p", SCHEMA, ids=lambda p: p.name)
def test_param_is_documented_and_default_valid(p):
    assert p.kind in KINDS
    assert p.label.strip() and p.why.strip()
    assert "\n" not in p.why, "why must be one line"
    assert p.group in ("artistic", "quality")
    if p.kind in ("float", "int"):
        assert p.min is not None and p.max is not None and p.min < p.max
        assert p.min <= p.default <= p.max
        if p.soft_min is not None:
            assert p.min <= p.soft_min
        if p.soft_max is not None:
            assert p.soft_max <= p.max
    if p.kind == "int":
        assert isinstance(p.default, int)
        if p.choices:
            assert p.default in p.choices
            assert all(p.min <= c <= p.max for c in p.choices)
        if p.odd:
            assert p.default % 2 == 1
    if p.kind == "enum":
        ids = [i[0] for i in p.items]
        assert p.default in ids and len(set(ids)) == len(ids)
        assert all(i[0] == i[0].upper() and i[1] and i[2] for i in p.items)
    if p.kind == "color":
        assert len(p.default) == 3 and all(p.min <= c <= p.max for c in p.default)
    if p.kind == "bool":
        assert isinstance(p.default, bool)


def test_names_unique_and_defaults_build():
    assert len(PARAMS) == len(SCHEMA)
    s = Settings()
    for p in SCHEMA:
        assert getattr(s, p.name) == (tuple(p.default) if p.kind == "color" else p.default)


def test_presets_valid():
    assert set(PRESETS) == set(PRESET_LABELS)
    assert sorted(v["quality"] for v in PRESETS.values()) == list(SAMPLE_COUNTS)
    for name, values in PRESETS.items():
        assert set(values) <= set(PARAMS)
        s = Settings.from_preset(name)
        for k, v in values.items():
            assert getattr(s, k) == v
    assert Settings.from_preset("very low").quality == 2
    assert Settings.from_preset("HIGH", radius=2.0).radius == 2.0


def _bad_value(p):
    if p.kind == "bool":
        return "yes"
    if p.kind == "enum":
        return "NOT_AN_ITEM"
    if p.kind == "color":
        return (0.0, 2.0 * p.max + 1.0, 0.0)
    if p.kind == "int" and p.choices:
        return max(p.choices) + 1
    return p.max + 1


@pytest.mark.parametrize("p", SCHEMA, ids=lambda p: p.name)
def test_bad_value_error_names_parameter(p):
    with pytest.raises(SettingsError) as e:
        Settings(**{p.name: _bad_value(p)})
    msg = str(e.value)
    assert msg.startswith(p.name + ":") and "\n" not in msg


@pytest.mark.parametrize("p", [p for p in SCHEMA if p.kind in ("float", "int")],
                         ids=lambda p: p.name)
def test_non_finite_and_below_min_rejected(p):
    for bad in (math.nan, math.inf, p.min - 1):
        with pytest.raises(SettingsError, match=p.name):
            Settings(**{p.name: bad})


def test_unknown_setting_and_preset_named():
    with pytest.raises(SettingsError, match="radiuss"):
        Settings(radiuss=1.0)
    with pytest.raises(SettingsError, match="preset"):
        Settings.from_preset("INSANE")


def test_odd_rule_enforced():
    odd = [p for p in SCHEMA if p.odd]
    assert odd
    for p in odd:
        with pytest.raises(SettingsError, match="odd"):
            Settings(**{p.name: p.default + 1})


def test_settings_immutable_and_replace():
    s = Settings()
    with pytest.raises(AttributeError):
        s.radius = 3.0
    t = s.replace(radius=3.0, culling="greedy")
    assert (t.radius, t.culling, s.radius) == (3.0, "GREEDY", 1.0)
