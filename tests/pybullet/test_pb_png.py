"""The PNG writer produces files a decoder reads back pixel for pixel."""

import struct
import zlib

from btuf_pybullet import png


def decode(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, {}
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + body) & 0xFFFFFFFF
        chunks.setdefault(kind, b"")
        chunks[kind] += body
        pos += 12 + length
    width, height, depth, colour = struct.unpack(">IIBB", chunks[b"IHDR"][:10])
    raw = zlib.decompress(chunks[b"IDAT"])
    rows = [raw[y * (width * 3 + 1):(y + 1) * (width * 3 + 1)] for y in range(height)]
    assert all(r[0] == 0 for r in rows)
    return width, height, depth, colour, b"".join(r[1:] for r in rows)


def test_roundtrip():
    rgba = bytes(range(256)) * 3  # 192 pixels
    rgb = png.rgba_to_rgb(rgba)
    assert len(rgb) == 192 * 3 and rgb[:3] == bytes([0, 1, 2]) and rgb[3:6] == bytes([4, 5, 6])
    w, h, depth, colour, pixels = decode(png.encode_rgb(16, 12, rgb))
    assert (w, h, depth, colour) == (16, 12, 8, 2) and pixels == rgb
