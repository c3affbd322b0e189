"""Unit parsing and conversion against closed-form values: every SI prefix, exponents, offsets (absolute and
relative), FMI unit definitions, and the messages of malformed units."""

from __future__ import annotations

import math

import pytest

from cosim.errors import ConfigError
from cosim.plants.units import BASE_UNITS, Affine, Unit, conversion, fmu_units, from_fmi, parse_unit, to_si

PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6,
            "G": 1e9}
#: symbol -> (SI factor, exponents as a dict)
SYMBOLS = {"m": (1.0, {"m": 1}), "g": (1e-3, {"kg": 1}), "s": (1.0, {"s": 1}), "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
           "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}), "rad": (1.0, {"rad": 1}), "Hz": (1.0, {"s": -1}),
           "l": (1e-3, {"m": 3}), "Pa": (1.0, {"kg": 1, "m": -1, "s": -2})}


def exponents(**e: int) -> tuple[int, ...]:
    return tuple(e.get(b, 0) for b in BASE_UNITS)


@pytest.mark.parametrize("prefix", list(PREFIXES))
@pytest.mark.parametrize("symbol", list(SYMBOLS))
def test_every_si_prefix_scales_every_si_symbol(prefix, symbol):
    unit = parse_unit(prefix + symbol)
    factor, dims = SYMBOLS[symbol]
    assert unit.factor == pytest.approx(PREFIXES[prefix] * factor, rel=1e-15)
    assert unit.exponents == exponents(**dims) and unit.offset == 0.0


@pytest.mark.parametrize("text, factor, dims", [
    ("cm2", 1e-4, {"m": 2}), ("mm3", 1e-9, {"m": 3}), ("km/h", 1000.0 / 3600.0, {"m": 1, "s": -1}),
    ("inch", 0.0254, {"m": 1}), ("rpm", 2 * math.pi / 60, {"rad": 1, "s": -1}), ("deg", math.pi / 180, {"rad": 1}),
    ("rev/min", 2 * math.pi / 60, {"rad": 1, "s": -1}), ("N.m/V", 1.0, {"s": 1, "A": 1}),
    ("kg.m2", 1.0, {"kg": 1, "m": 2}), ("m/s2", 1.0, {"m": 1, "s": -2}), ("1/m", 1.0, {"m": -1}),
    ("s-1", 1.0, {"s": -1}), ("m10", 1.0, {"m": 10}), ("bar", 1e5, {"kg": 1, "m": -1, "s": -2}),
    ("ms^-2", 1e6, {"s": -2}), ("uN*mm", 1e-9, {"kg": 1, "m": 2, "s": -2}),
])
def test_compound_units_in_closed_form(text, factor, dims):
    unit = parse_unit(text)
    assert unit.factor == pytest.approx(factor, rel=1e-14)
    assert unit.exponents == exponents(**dims)
    assert unit.name == text


def test_a_prefix_applies_before_the_exponent():
    assert parse_unit("cm2").factor == pytest.approx(parse_unit("cm").factor ** 2, rel=1e-15)
    assert parse_unit("km-1").factor == pytest.approx(1e-3, rel=1e-15)


@pytest.mark.parametrize("text", ["kmin", "kdeg", "crpm", "kinch", "mdegC", "kbar"])
def test_a_prefix_on_a_symbol_that_takes_none_is_refused(text):
    with pytest.raises(ConfigError, match=rf"unknown unit symbol '{text}' in '{text}'"):
        parse_unit(text)


def test_degrees_celsius_convert_with_their_offset_and_differences_without():
    degC, kelvin = parse_unit("degC"), parse_unit("K")
    assert degC.offset == 273.15 and degC.factor == 1.0
    assert conversion(degC, kelvin)(20.0) == pytest.approx(293.15, abs=1e-12)
    assert conversion(kelvin, degC)(0.0) == pytest.approx(-273.15, abs=1e-12)
    assert conversion(degC, kelvin, relative=True)(10.0) == pytest.approx(10.0, abs=1e-12)
    assert conversion(kelvin, degC, relative=True)(10.0) == pytest.approx(10.0, abs=1e-12)
    assert to_si(degC)(0.0) == 273.15 and to_si(degC, relative=True)(0.0) == 0.0


FAHRENHEIT = {"K": 1, "factor": 5.0 / 9.0, "offset": 273.15 - 32.0 * 5.0 / 9.0}


def test_an_fmus_unit_with_factor_and_offset_converts_in_closed_form():
    """An FMU declaring degF (factor 5/9, offset 255.372 K) against degC: 212 F is 100 C, 32 F is 0 C, and an
    18 F difference is 10 K."""
    degF = from_fmi("degF", FAHRENHEIT)
    assert degF.name == "degF" and degF.exponents == exponents(K=1)
    degC = parse_unit("degC")
    assert conversion(degF, degC)(212.0) == pytest.approx(100.0, abs=1e-12)
    assert conversion(degF, degC)(32.0) == pytest.approx(0.0, abs=1e-12)
    assert conversion(degC, degF)(-40.0) == pytest.approx(-40.0, abs=1e-12)
    assert conversion(degF, degC, relative=True)(18.0) == pytest.approx(10.0, abs=1e-12)
    assert conversion(degF, parse_unit("K"), relative=True)(9.0) == pytest.approx(5.0, abs=1e-12)


def test_an_fmi_unit_defaults_missing_exponents_to_zero_and_the_factor_to_one():
    unit = from_fmi("mm/s", {"m": 1, "s": -1, "factor": 1e-3})
    assert unit.exponents == exponents(m=1, s=-1) and unit.factor == 1e-3 and unit.offset == 0.0
    bare = from_fmi("K", {"K": 1})
    assert bare.factor == 1.0 and bare.offset == 0.0 and bare.exponents == exponents(K=1)
    assert from_fmi("x", {"factor": 0.0}).factor == 0.0  # an explicit factor is kept, even 0
    assert from_fmi("x", {"m": None, "offset": None}).exponents == exponents()


def test_the_units_of_an_fmu_keep_their_names():
    class Archive:
        unit_definitions = {"degF": FAHRENHEIT, "mm": {"m": 1, "factor": 1e-3}}

    units = fmu_units(Archive())
    assert sorted(units) == ["degF", "mm"]
    assert units["mm"].name == "mm" and units["mm"].factor == 1e-3
    assert units["degF"].name == "degF" and units["degF"].offset == pytest.approx(255.37222222222223)


def test_affine_maps_compose_and_invert_with_their_offsets():
    a, b = Affine(2.0, 3.0), Affine(-0.5, 7.0)
    for x in (-2.0, 0.0, 1.5):
        assert a.then(b)(x) == pytest.approx(b(a(x)), abs=1e-14)
        assert a.inverse()(a(x)) == pytest.approx(x, abs=1e-14)
        assert b.then(a).inverse()(b.then(a)(x)) == pytest.approx(x, abs=1e-14)


def test_products_and_powers_name_themselves_and_drop_offsets():
    m, s = parse_unit("m"), parse_unit("s")
    assert m.times(s).name == "m.s" and m.times(s, "ms").name == "ms"
    assert m.power(2).name == "m^2" and m.power(2).exponents == exponents(m=2)
    assert parse_unit("km").power(3).factor == pytest.approx(1e9)
    assert parse_unit("degC").times(s).offset == 0.0


def test_conversion_between_different_dimensions_is_refused():
    with pytest.raises(ConfigError, match=r"cannot convert m \[m\] to s \[s\]: different dimensions"):
        conversion(parse_unit("m"), parse_unit("s"))


@pytest.mark.parametrize("text, message", [
    ("N.m//V", r"unit 'N.m//V' has more than one '/'"),
    ("m/s/s", r"unit 'm/s/s' has more than one '/'"),
    ("N..m", r"malformed unit 'N..m': empty factor"),
    ("m/degC", r"unit 'm/degC': a unit with an offset cannot divide"),
    ("degC.m", r"unit 'degC.m': degC has an offset and cannot be combined"),
    ("degC2", r"unit 'degC2': degC has an offset and cannot be combined"),
    ("m!", r"malformed unit factor 'm!' in 'm!'"),
    ("m100", r"unit 'm100': the exponent of m \(3 digits\) is out of range: at most 2 digits"),
    ("furlong", r"unknown unit symbol 'furlong' in 'furlong'; known symbols: g, m, s, "),
    ("kN.furlong/s", r"unknown unit symbol 'furlong' in 'kN.furlong/s'"),
    ("N/furlong", r"unknown unit symbol 'furlong' in 'N/furlong'"),
])
def test_malformed_units_are_refused_naming_the_unit(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_unit(text)


def test_a_long_unit_is_shortened_in_its_message():
    text = "m" + "N." * 30 + "m999"
    with pytest.raises(ConfigError) as info:
        parse_unit(text)
    assert f"unit {text[:37] + '...'!r}: the exponent of m (3 digits)" in str(info.value)


@pytest.mark.parametrize("value", ["", "   ", None, 3])
def test_a_unit_must_be_a_non_empty_string(value):
    with pytest.raises(ConfigError, match=r"a unit must be a non-empty string such as 'N.m/V', got "):
        parse_unit(value)


def test_dimensionless_forms():
    for text in ("1", "1/1"):
        unit = parse_unit(text)
        assert unit.exponents == exponents() and unit.factor == 1.0
    assert Unit("x").dimension == "1" and parse_unit("N").dimension == "kg.m.s-2"
    assert parse_unit("N").describe() == "N [kg.m.s-2]"


def test_a_factor_of_one_in_a_product_is_no_factor():
    assert parse_unit("1.m").exponents == exponents(m=1) and parse_unit("1.m").factor == 1.0
    assert parse_unit("1.kg/1.s").exponents == exponents(kg=1, s=-1)


def test_a_factor_too_large_to_compute_is_a_message():
    with pytest.raises(ConfigError, match=r"unit 'Gm99': Gm99 is too large or too small a factor to compute"):
        parse_unit("Gm99")


@pytest.mark.parametrize("length, shown_whole", [(40, True), (41, False)])
def test_a_unit_is_shown_whole_up_to_40_characters(length, shown_whole):
    text = "N." * ((length - 4) // 2) + "m999"
    text = "k" * (length - len(text)) + text if len(text) < length else text
    text = ("m" if len(text) < length else "") + text
    assert len(text) == length
    with pytest.raises(ConfigError) as info:
        parse_unit(text)
    shown = text if shown_whole else text[:37] + "..."
    assert f"unit {shown!r}: the exponent of m (3 digits)" in str(info.value)
