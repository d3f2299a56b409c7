"""Image I/O (PNG 8/16-bit, EXR half/float) and the host normal encoding."""

from __future__ import annotations

import os

import numpy as np
import png
import pytest

from warpbump.encoding import decode_normals, encode_normals, parse_green
from warpbump.io.images import QUANT_BIAS_LSB, read_image, read_image_raw, to_png_samples, write_image
from warpbump.types import GreenConvention, InputError

SHAPES = {"grey": (7, 5), "rgb": (7, 5, 3), "rgba": (7, 5, 4)}


# ---------------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("layout", sorted(SHAPES))
def test_png16_round_trip_is_bit_exact(tmp_path, rng, layout):
    data = rng.integers(0, 65536, size=SHAPES[layout], dtype=np.uint16)
    data[0, 0] = 0
    data[-1, -1] = 65535
    path = write_image(tmp_path / "a.png", data)
    back, info = read_image_raw(path)
    assert back.dtype == np.uint16 and info["bit_depth"] == 16
    assert info["channels"] == (1 if data.ndim == 2 else data.shape[2])
    np.testing.assert_array_equal(back, data)
    # Float read then float write reproduces the same integers.
    write_image(tmp_path / "b.png", read_image(path), bit_depth=16)
    np.testing.assert_array_equal(read_image_raw(tmp_path / "b.png")[0], data)


@pytest.mark.parametrize("layout", sorted(SHAPES))
def test_png8_round_trip_is_bit_exact(tmp_path, rng, layout):
    data = rng.integers(0, 256, size=SHAPES[layout], dtype=np.uint8)
    write_image(tmp_path / "a.png", data)
    back, info = read_image_raw(tmp_path / "a.png")
    assert back.dtype == np.uint8 and info["bit_depth"] == 8
    np.testing.assert_array_equal(back, data)
    floats = read_image(tmp_path / "a.png")
    assert floats.dtype == np.float32
    np.testing.assert_array_equal(floats, (data / 255.0).astype(np.float32))
    write_image(tmp_path / "b.png", floats, bit_depth=8)
    np.testing.assert_array_equal(read_image_raw(tmp_path / "b.png")[0], data)


def test_png_row_zero_is_top_row(tmp_path):
    data = np.zeros((4, 3), dtype=np.uint8)
    data[0, :] = 255  # top row white
    write_image(tmp_path / "a.png", data)
    width, height, rows, _ = png.Reader(filename=str(tmp_path / "a.png")).read()
    first = list(next(iter(rows)))
    assert (width, height) == (3, 4) and first == [255, 255, 255]


@pytest.mark.parametrize("layout", sorted(SHAPES))
def test_exr_float_round_trip_is_bit_exact(tmp_path, rng, layout):
    data = (rng.standard_normal(SHAPES[layout]) * 1e3).astype(np.float32)
    data.flat[0] = -3.5e7
    data.flat[1] = 1.0e30
    data.flat[2] = 1.0e-30
    path = write_image(tmp_path / "a.exr", data, exr_type="float")
    back, info = read_image_raw(path)
    assert info["pixel_type"] == "float" and back.dtype == np.float32
    np.testing.assert_array_equal(back, data)
    np.testing.assert_array_equal(read_image(path), data)


@pytest.mark.parametrize("layout", sorted(SHAPES))
def test_exr_half_round_trip_within_half_precision(tmp_path, rng, layout):
    data = (rng.standard_normal(SHAPES[layout]) * 100).astype(np.float32)
    write_image(tmp_path / "a.exr", data, exr_type="half")
    back, info = read_image_raw(tmp_path / "a.exr")
    assert info["pixel_type"] == "half" and back.dtype == np.float16
    # float16 has an 11-bit significand: relative error ≤ 2^-11 for normal numbers.
    np.testing.assert_allclose(read_image(tmp_path / "a.exr"), data, rtol=2.0**-11, atol=1e-7)
    np.testing.assert_array_equal(back, data.astype(np.float16))


def test_exr_channel_names(tmp_path):
    import OpenEXR

    write_image(tmp_path / "g.exr", np.zeros((3, 4), np.float32))
    write_image(tmp_path / "c.exr", np.zeros((3, 4, 4), np.float32))
    assert set(OpenEXR.File(str(tmp_path / "g.exr"), separate_channels=True).channels()) == {"Y"}
    names = set(OpenEXR.File(str(tmp_path / "c.exr"), separate_channels=True).channels())
    assert names == {"R", "G", "B", "A"}


def test_exr_half_overflow_is_input_error(tmp_path):
    with pytest.raises(InputError, match="half"):
        write_image(tmp_path / "a.exr", np.full((2, 2), 1e6, np.float32), exr_type="half")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# quantisation and normal encoding


def test_flat_normal_encodes_to_128_128_255_and_32768_32768_65535(tmp_path):
    n = np.zeros((4, 6, 3), np.float32)
    n[..., 2] = 1.0
    rgb = encode_normals(n)
    assert np.all(rgb == np.array([0.5, 0.5, 1.0], np.float32))
    write_image(tmp_path / "n8.png", rgb, bit_depth=8)
    write_image(tmp_path / "n16.png", rgb, bit_depth=16)
    assert np.all(read_image_raw(tmp_path / "n8.png")[0] == [128, 128, 255])
    assert np.all(read_image_raw(tmp_path / "n16.png")[0] == [32768, 32768, 65535])


def test_flat_normal_survives_float32_noise():
    # A normal whose x is a rounding error away from 0 must still land on the flat value.
    x = np.array([-2e-7, -1e-7, 0.0, 1e-7], np.float32)
    n = np.stack([x, x, np.ones_like(x)], axis=-1)
    rgb = encode_normals(n / np.linalg.norm(n, axis=-1, keepdims=True))
    assert np.all(to_png_samples(rgb, bit_depth=8)[0] == [128, 128, 255])
    assert np.all(to_png_samples(rgb, bit_depth=16)[0] == [32768, 32768, 65535])


def test_quantisation_rule():
    # q = floor(clip(x, 0, 1)·maxval + 0.5 + 1/64): round to nearest, with ties and the last
    # 1/64 step below a tie going up (127.49 → 128 is the bias at work; 127.48 → 127 is not).
    x = np.array([0.0, 1.0, -0.5, 2.0, 0.25, 1 / 255, 127.48 / 255, 127.49 / 255, 127.51 / 255])
    q8, _ = to_png_samples(x.reshape(1, -1), bit_depth=8)
    expected = np.floor(np.clip(x, 0, 1) * 255 + 0.5 + QUANT_BIAS_LSB)
    np.testing.assert_array_equal(q8[0], expected)
    np.testing.assert_array_equal(q8[0], [0, 255, 0, 255, 64, 1, 127, 128, 128])
    assert QUANT_BIAS_LSB == 1 / 64


def test_encode_decode_normals_round_trip(rng):
    n = rng.standard_normal((50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    for green in ("gl", "dx", GreenConvention.GL, GreenConvention.DX):
        rgb = encode_normals(n, green)
        assert rgb.min() >= 0 and rgb.max() <= 1
        np.testing.assert_allclose(decode_normals(rgb, green), n, atol=1e-6)


def test_dx_flips_green(tmp_path):
    n = np.array([[[0.6, 0.8, 0.0], [0.0, -0.6, 0.8]]], np.float32)
    gl = encode_normals(n, "gl")
    dx = encode_normals(n, "dx")
    np.testing.assert_array_equal(dx[..., [0, 2]], gl[..., [0, 2]])
    np.testing.assert_allclose(dx[..., 1], 1.0 - gl[..., 1], atol=1e-7)
    np.testing.assert_allclose(dx[0, 0], [0.8, 0.1, 0.5], atol=1e-7)
    # Reading back a DX map with the wrong convention mirrors y; with the right one it does not.
    write_image(tmp_path / "dx.png", dx, bit_depth=16)
    samples, _ = read_image_raw(tmp_path / "dx.png")
    np.testing.assert_allclose(decode_normals(samples, "dx"), n, atol=1e-4)
    np.testing.assert_allclose(decode_normals(samples, "gl")[..., 1], -n[..., 1], atol=1e-4)


def test_decode_8bit_flat_and_zero():
    assert np.allclose(decode_normals(np.array([128, 128, 255], np.uint8)), [0, 0, 1], atol=0.01)
    np.testing.assert_array_equal(decode_normals(np.array([0.5, 0.5, 0.5])), [0, 0, 1])


def test_bad_green_convention():
    with pytest.raises(InputError):
        encode_normals(np.zeros((1, 3)), "up")
    with pytest.raises(InputError):
        parse_green(3)
    assert parse_green("DirectX") is GreenConvention.DX


def test_encode_rejects_wrong_shape():
    with pytest.raises(InputError):
        encode_normals(np.zeros((4, 2)))
    with pytest.raises(InputError):
        decode_normals(np.zeros((4, 4)))


# ---------------------------------------------------------------------------------------------
# dither


@pytest.mark.parametrize("mode", ["ordered", "random"])
@pytest.mark.parametrize("depth", [8, 16])
def test_dither_is_deterministic_bounded_and_unbiased(mode, depth):
    maxval = 2**depth - 1
    # A slow gradient spanning a few steps: plain rounding would give visible bands.
    ramp = np.linspace(10.0, 14.0, 512) / maxval
    x = np.tile(ramp, (64, 1))
    a, _ = to_png_samples(x, bit_depth=depth, dither=mode, rng_seed=7)
    b, _ = to_png_samples(x, bit_depth=depth, dither=mode, rng_seed=7)
    np.testing.assert_array_equal(a, b)
    err = a.astype(np.float64) - x * maxval
    assert np.all(np.abs(err) < 1.0)
    assert abs(err.mean()) < 0.01
    # Locally too: over every 64-row × 8-column block (one tile of the Bayer pattern) the mean
    # error stays small, so the dithered gradient has no bands.
    assert np.abs(err.reshape(64, -1, 8).mean(axis=(0, 2))).max() < 0.1
    # Exact levels stay exact.
    levels = np.arange(0, 40, dtype=np.float64).reshape(5, 8) / maxval
    np.testing.assert_array_equal(to_png_samples(levels, bit_depth=depth, dither=mode)[0], levels * maxval)


def test_dither_is_seamless_across_row_blocks():
    # Quantisation runs in blocks of rows; the ordered pattern must continue across them.
    x = np.full((600, 24), 0.37)
    q, _ = to_png_samples(x, bit_depth=8, dither="ordered")
    np.testing.assert_array_equal(q[8:], q[:-8])
    plain, _ = to_png_samples(np.linspace(0, 1, 600 * 7).reshape(600, 7), bit_depth=16)
    expected = np.floor(np.linspace(0, 1, 600 * 7).reshape(600, 7) * 65535 + 0.5 + QUANT_BIAS_LSB)
    np.testing.assert_array_equal(plain, expected)


def test_random_dither_depends_on_seed():
    x = np.full((16, 16), 0.3)
    a, _ = to_png_samples(x, bit_depth=8, dither="random", rng_seed=1)
    b, _ = to_png_samples(x, bit_depth=8, dither="random", rng_seed=2)
    assert not np.array_equal(a, b)


def test_dither_written_file_matches_samples(tmp_path):
    x = np.tile(np.linspace(0, 1, 300), (20, 1))[..., None].repeat(3, axis=2)
    write_image(tmp_path / "d.png", x, bit_depth=8, dither=True, rng_seed=3)
    expected, _ = to_png_samples(x, bit_depth=8, dither="ordered")
    np.testing.assert_array_equal(read_image_raw(tmp_path / "d.png")[0], expected)


def test_bad_dither_mode(tmp_path):
    with pytest.raises(InputError):
        write_image(tmp_path / "a.png", np.zeros((2, 2)), dither="blue")
    with pytest.raises(InputError):
        write_image(tmp_path / "a.exr", np.zeros((2, 2)), dither=True)


# ---------------------------------------------------------------------------------------------
# failures: atomicity and errors


def test_atomic_write_leaves_nothing_on_failure(tmp_path, monkeypatch):
    def broken_write_packed(self, outfile, rows):
        outfile.write(b"\x89PNG\r\n\x1a\n partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(png.Writer, "write_packed", broken_write_packed)
    with pytest.raises(InputError, match="No space left"):
        write_image(tmp_path / "out.png", np.zeros((8, 8, 3)))
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "out.png"
    write_image(target, np.full((2, 2), 7, np.uint8))
    before = target.read_bytes()

    def interrupted(self, outfile, rows):
        outfile.write(b"junk")
        raise KeyboardInterrupt

    monkeypatch.setattr(png.Writer, "write_packed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_image(target, np.zeros((8, 8)))
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_failed_staged_directory_removes_the_parents_it_made(tmp_path):
    from warpbump.io.files import staged_directory

    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "file").write_text("the user's")
    with pytest.raises(OSError), staged_directory(tmp_path / "kept" / "a" / "b" / "maps") as staging:
        (staging / "normal.png").write_bytes(b"half")
        raise OSError(28, "No space left on device")
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["file"]
    with staged_directory(tmp_path / "kept" / "a" / "maps") as staging:  # success keeps them
        (staging / "normal.png").write_bytes(b"whole")
    assert (tmp_path / "kept" / "a" / "maps" / "normal.png").read_bytes() == b"whole"


@pytest.mark.parametrize("name", ["a.png", "a.exr"])
def test_missing_output_directory(tmp_path, name):
    with pytest.raises(InputError, match="does not exist"):
        write_image(tmp_path / "nowhere" / name, np.zeros((2, 2)))
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_directory(tmp_path):
    """A directory without write permission; as root (CI) permissions do not bind, so use /proc,
    where nobody can create files."""
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        with pytest.raises(InputError, match="cannot write"):
            write_image("/proc/warpbump-test.png", np.zeros((2, 2)))
        assert not os.path.exists("/proc/warpbump-test.png")
        return
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            write_image(locked / "a.png", np.zeros((2, 2)))
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)


@pytest.mark.parametrize("name", ["bad.png", "bad.exr"])
def test_corrupt_file_is_input_error(tmp_path, rng, name):
    path = tmp_path / name
    path.write_bytes(rng.integers(0, 256, 512, dtype=np.uint8).tobytes())
    with pytest.raises(InputError) as info:
        read_image(path)
    assert "\n" not in str(info.value)


def test_truncated_png_is_input_error(tmp_path, rng):
    path = write_image(tmp_path / "t.png", rng.random((64, 64, 3)))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InputError):
        read_image(path)


@pytest.mark.parametrize("name", ["missing.png", "missing.exr"])
def test_missing_file_is_input_error(tmp_path, name):
    with pytest.raises(InputError, match="not found"):
        read_image(tmp_path / name)


def test_unsupported_extension(tmp_path):
    with pytest.raises(InputError, match="unsupported"):
        write_image(tmp_path / "a.jpg", np.zeros((2, 2)))
    (tmp_path / "a.tga").write_bytes(b"x")
    with pytest.raises(InputError, match="unsupported"):
        read_image(tmp_path / "a.tga")


@pytest.mark.parametrize(
    "data",
    [np.zeros((2, 2, 2)), np.zeros((3,)), np.zeros((2, 2, 5)), np.zeros((0, 4)), np.zeros((2, 2), np.int32)],
    ids=["2ch", "1d", "5ch", "empty", "int32"],
)
def test_bad_array_is_input_error(tmp_path, data):
    with pytest.raises(InputError):
        write_image(tmp_path / "a.png", data)
    assert list(tmp_path.iterdir()) == []


def test_nan_in_png_is_input_error(tmp_path):
    data = np.zeros((2, 2))
    data[1, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        write_image(tmp_path / "a.png", data)
    # EXR stores NaN faithfully.
    write_image(tmp_path / "a.exr", data)
    assert np.isnan(read_image(tmp_path / "a.exr")[1, 1])


def test_integer_depth_mismatch(tmp_path):
    with pytest.raises(InputError):
        write_image(tmp_path / "a.png", np.zeros((2, 2), np.uint16), bit_depth=8)
    with pytest.raises(InputError):
        write_image(tmp_path / "a.png", np.zeros((2, 2)), bit_depth=12)


def test_grey_alpha_png_reads_as_rgba(tmp_path):
    path = tmp_path / "la.png"
    with open(path, "wb") as f:
        png.Writer(2, 1, greyscale=True, alpha=True, bitdepth=8).write(f, [[10, 200, 30, 40]])
    data, info = read_image_raw(path)
    assert data.shape == (1, 2, 4) and info["channels"] == 4
    np.testing.assert_array_equal(data[0], [[10, 10, 10, 200], [30, 30, 30, 40]])


def test_palette_png_reads_as_rgb(tmp_path):
    path = tmp_path / "p.png"
    with open(path, "wb") as f:
        png.Writer(3, 1, palette=[(255, 0, 0), (0, 255, 0)], bitdepth=8).write(f, [[0, 1, 0]])
    data, info = read_image_raw(path)
    np.testing.assert_array_equal(data[0], [[255, 0, 0], [0, 255, 0], [255, 0, 0]])
    assert info["bit_depth"] == 8


def test_importing_module_does_not_load_codecs():
    import subprocess
    import sys

    code = "import sys, warpbump.io.images; print('png' in sys.modules, 'OpenEXR' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_srgb_transfer_is_iec_61966_2_1():
    """linear → sRGB against the standard's piecewise curve in float64 (linear below 0.0031308,
    a 2.4 power above) and the 8-bit codes every image tool agrees on."""
    from warpbump.encoding import linear_to_srgb

    x = np.concatenate([np.linspace(0, 0.01, 101), np.linspace(0.01, 1, 991)])
    ref = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(linear_to_srgb(x), ref, atol=2e-7)
    codes = np.round(255 * linear_to_srgb(np.array([0.001, 0.005, 0.01, 0.05, 0.18, 0.5, 1.0])))
    assert codes.tolist() == [3, 16, 25, 63, 118, 188, 255]  # 18 % grey is 118, half is 188
    np.testing.assert_allclose(linear_to_srgb(np.array([-0.5, 2.0])), [0.0, 1.0], atol=1e-7)  # clipped


def test_srgb_decode_inverts_the_encode():
    from warpbump.encoding import linear_to_srgb, srgb_to_linear

    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x).astype(np.float64)), x, atol=1e-6)
    assert srgb_to_linear(np.array([188 / 255]))[0] == pytest.approx(0.5029, abs=2e-4)  # 188 ≈ half
    assert srgb_to_linear(np.zeros(2, np.float32)).dtype == np.float32
