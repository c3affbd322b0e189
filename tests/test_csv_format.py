"""One CSV number format: the native formatter writes exactly the bytes of Python's "%.17g", which read back
to the same floats."""

from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from cosim import native
from cosim.results import csv_format


def _python_text(block: np.ndarray) -> bytes:
    line = ",".join(["%.17g"] * block.shape[1]) + "\n"
    return ((line * block.shape[0]) % tuple(block.ravel().tolist())).encode()


def _values() -> np.ndarray:
    rng = np.random.default_rng(18)
    n = 40_000
    wide = 10.0 ** rng.uniform(-320, 308, n) * rng.choice([-1.0, 1.0], n)  # every decade, subnormals too
    usual = 10.0 ** rng.uniform(-13, 17, n) * rng.choice([-1.0, 1.0], n)  # the fast path's range and beyond
    steps = np.arange(n) * 1e-3  # times of a run
    scale = 10.0 ** rng.integers(0, 6, n)
    decimals = np.round(rng.uniform(-100, 100, n) * scale) / scale  # short decimals, near-ties
    powers = np.concatenate([10.0 ** np.arange(-20, 20), -(10.0 ** np.arange(-20, 20)),
                             np.nextafter(10.0 ** np.arange(-20, 20), 0), np.nextafter(10.0 ** np.arange(-20, 20), 1e300)])
    special = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308, 0.5, 2.5, 1e16, 1e-11])
    values = np.concatenate([wide, usual, steps, decimals, powers, special])
    return values[: values.size // 10 * 10].reshape(-1, 10)


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_native_formatting_writes_the_bytes_of_python_percent_17g():
    block = _values()
    assert csv_format.format_rows(block) == _python_text(block)


def test_csv_text_reads_back_to_the_same_floats(monkeypatch):
    block = _values()
    for setting in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE", setting)
        text = csv_format.format_rows(block).decode()
        back = np.array([[float(v) for v in line.split(",")] for line in text.splitlines()])
        np.testing.assert_array_equal(back, block)
        assert (np.signbit(back) == np.signbit(block)).all()


def _every_kind_of_double() -> np.ndarray:
    rng = np.random.default_rng(27)
    n = 300_000
    bits = rng.integers(0, 2**63, n, dtype=np.uint64) | (rng.integers(0, 2, n, dtype=np.uint64) << np.uint64(63))
    random_bits = bits.view(np.float64)
    decades = 10.0 ** np.arange(-323, 309)
    edges = np.concatenate([decades, np.nextafter(decades, 0), np.nextafter(decades, np.inf)])
    halves = np.arange(1, 50_000) * 0.5  # exact ties of the 17th digit and beyond
    powers_of_two = 2.0 ** np.arange(-1074, 1024)  # subnormals to the largest
    big_integers = (2.0**53 + np.arange(2000)) * 16.0  # integers beyond 1e17 whose 17 digits round
    values = np.concatenate([random_bits, edges, -edges, halves, powers_of_two, big_integers])
    values = values[np.isfinite(values)]
    return values[: values.size // 10 * 10].reshape(-1, 10)


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_native_formatting_of_every_kind_of_double_is_python_percent_17g():
    block = _every_kind_of_double()
    assert csv_format.format_rows(block) == _python_text(block)


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_a_formatter_reused_for_a_smaller_block_writes_only_that_block():
    formatter = csv_format.RowFormatter()
    big = _values()
    small = np.array([[0.1, -2.5e-7, 1e300], [np.nan, -0.0, 123456789.0]])
    assert bytes(formatter.format(big)) == _python_text(big)
    assert bytes(formatter.format(small)) == _python_text(small)


def test_the_power_of_ten_table_holds_each_power_rounded_down_to_128_bits():
    header = (Path(native.__file__).parent / "pow10_table.h").read_text()
    numbers = {name: [int(v.rstrip("ULL"), 0) for v in re.findall(r"-?0x[0-9a-f]+ULL|-?\d+", body)]
               for name, body in re.findall(r"static const \w+(?: \w+)* (POW10_\w+)\[\] = \{(.*?)\};", header, re.S)}
    low, high = (int(v) for v in re.findall(r"#define POW10_M(?:IN|AX) \((-?\d+)\)", header))
    assert low <= 16 - 308 - 1 and high >= 16 + 324 + 1  # every decimal exponent of a double, and one each side
    for i, p in enumerate(range(low, high + 1)):
        significand = (numbers["POW10_HIGH"][i] << 64) | numbers["POW10_LOW"][i]
        shift = numbers["POW10_SHIFT"][i]
        assert 2**127 <= significand < 2**128
        # significand * 2^shift <= 10^p < (significand + 1) * 2^shift, in exact integers
        left, right = (10**p, 1) if p >= 0 else (1, 10**-p)
        if shift >= 0:
            assert significand * 2**shift * right <= left < (significand + 1) * 2**shift * right
        else:
            assert significand * right <= left * 2**-shift < (significand + 1) * right


def _ties_of_the_17th_digit() -> np.ndarray:
    """Doubles whose exact decimal has 18 significant digits, the last a 5: n + 1/4 and n + 3/4 for n of 16 digits
    in [2^50, 2^51), where doubles are a quarter apart (round half to even decides their 17th digit)."""
    n = 2.0**50 + np.arange(0, 4000) * 97.0
    return np.concatenate([n + 0.25, n + 0.75, -(n + 0.25)])


def _slow_values(values: np.ndarray) -> int:
    block = np.ascontiguousarray(values, dtype=np.float64)
    return native.library().cosim_csv_slow_values(block.ctypes.data, block.size)


def _is_a_tie(value: float) -> bool:
    """Whether the exact decimal value of ``value`` has 18 significant digits, the last a 5 (a tie at the 17th)."""
    digits = Decimal(value).normalize().as_tuple().digits
    return len(digits) == 18 and digits[-1] == 5


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_only_exact_ties_of_the_17th_digit_are_left_to_snprintf():
    ties = _ties_of_the_17th_digit()
    assert all(_is_a_tie(v) for v in ties)
    assert _python_text(ties.reshape(-1, 1)) == csv_format.format_rows(ties.reshape(-1, 1))
    assert _slow_values(ties) == ties.size  # every tie goes to snprintf (round half to even on the exact value)
    rng = np.random.default_rng(9)
    others = np.concatenate([rng.uniform(-1, 1, 100_000) * 10.0 ** rng.integers(-300, 300, 100_000),
                             np.arange(100_000) * 1e-3, 2.0 ** np.arange(-1074, 1024)])
    expected = sum(_is_a_tie(v) for v in others.tolist())
    assert 0 < expected < 200  # 2^-25 is one, and a few random values with three binary places near 1e15
    assert _slow_values(others) == expected  # the fast path settles everything but the ties
    assert _slow_values(np.array([0.0, -0.0, np.nan, np.inf, -np.inf])) == 0  # spelled without digits


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_the_formatter_refuses_a_buffer_it_could_overrun_and_writes_nothing_past_it():
    import ctypes

    lib = native.library()
    value = np.array([-1.2345678901234567e-300])  # the widest text: 24 characters and a newline
    room = 41  # the formatter asks for 41 free bytes before each value (its eight-byte stores)
    for size, expected in ((room, len(b"-1.2345678901234567e-300\n")), (room - 1, -1)):
        guard = ctypes.create_string_buffer(b"\xaa" * (size + 64), size + 64)
        assert lib.cosim_format_csv(value.ctypes.data, 1, 1, guard, size) == expected
        assert guard.raw[size:] == b"\xaa" * 64  # nothing written past the buffer it was given
    assert bytes(guard.raw[:size]) == b"\xaa" * size  # refused: nothing written at all


@pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")
def test_the_slow_value_count_reads_only_the_values_it_is_given():
    ties = _ties_of_the_17th_digit()[:10].copy()
    assert _slow_values(ties[:9]) == 9  # the tenth, right after them in memory, is not counted
