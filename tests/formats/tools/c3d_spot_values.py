#!/usr/bin/env python3
"""Independent spot values for the C3D golden tests (tests/formats/c3d_reader_test.cpp).

Decodes the raw bytes with `struct` only (no C3D library, no code shared with the C++ reader)
and prints, for each file given, the header facts and a few samples as C++ initialisers:
first sample, a middle one, the last one, and the first missing one. Run once:

    python3 tests/formats/tools/c3d_spot_values.py tests/data/*.c3d
"""
import math
import struct
import sys


def vax_f(raw):
    """DEC VAX F-floating: two little-endian 16-bit words, sign/exponent word first."""
    high, low = struct.unpack('<HH', raw)
    exponent = (high >> 7) & 0xFF
    if exponent == 0:
        return float('nan') if high & 0x8000 else 0.0
    mantissa = 1.0 + (((high & 0x7F) << 16) | low) / 2.0**23
    value = math.ldexp(mantissa, exponent - 129)
    return -value if high & 0x8000 else value


class File:
    def __init__(self, path):
        self.data = open(path, 'rb').read()
        section = (self.data[0] - 1) * 512
        self.processor = self.data[section + 3]
        self.big = self.processor == 86
        self.dec = self.processor == 85
        self.params = {}
        groups = {}
        raw = []
        pos = section + 4
        while True:
            name_length = abs(struct.unpack_from('b', self.data, pos)[0])
            if name_length == 0:
                break
            group = struct.unpack_from('b', self.data, pos + 1)[0]
            name = self.data[pos + 2:pos + 2 + name_length].decode('latin1').upper()
            offset_pos = pos + 2 + name_length
            offset = self.i16(offset_pos)
            if group < 0:
                groups[-group] = name
            else:
                kind = struct.unpack_from('b', self.data, offset_pos + 2)[0]
                dims = list(self.data[offset_pos + 4:offset_pos + 4 + self.data[offset_pos + 3]])
                raw.append((group, name, kind, dims, offset_pos + 4 + len(dims)))
            if offset == 0:
                break
            pos = offset_pos + offset
        for group, name, kind, dims, start in raw:
            self.params[(groups.get(group, '?'), name)] = (kind, dims, start)

    def u16(self, pos):
        return struct.unpack_from('>H' if self.big else '<H', self.data, pos)[0]

    def i16(self, pos):
        return struct.unpack_from('>h' if self.big else '<h', self.data, pos)[0]

    def f32(self, pos):
        if self.dec:
            return vax_f(self.data[pos:pos + 4])
        return struct.unpack_from('>f' if self.big else '<f', self.data, pos)[0]

    def number(self, group, name):
        kind, dims, start = self.params[(group, name)]
        return {1: lambda: self.data[start], 2: lambda: self.u16(start),
                4: lambda: self.f32(start)}[kind]()

    def labels(self):
        kind, dims, start = self.params[('POINT', 'LABELS')]
        width, count = dims
        return [self.data[start + i * width:start + (i + 1) * width].decode('latin1').rstrip(' \0')
                for i in range(count)]


def main():
    for path in sys.argv[1:]:
        c = File(path)
        points, analog, first, last = c.u16(2), c.u16(4), c.u16(6), c.u16(8)
        scale = c.number('POINT', 'SCALE')
        start = (c.number('POINT', 'DATA_START') - 1) * 512
        word = 4 if scale < 0 else 2
        frame_bytes = (4 * points + analog) * word
        frames = last - first + 1

        def sample(frame, marker):
            pos = start + frame * frame_bytes + marker * 4 * word
            if scale < 0:
                x, y, z, r = (c.f32(pos + 4 * k) for k in range(4))
            else:
                x, y, z = (c.i16(pos + 2 * k) * scale for k in range(3))
                r = c.i16(pos + 6)
            missing = r < 0 or not all(map(math.isfinite, (x, y, z))) or x == y == z == 0
            residual = (int(r) & 0xFF) * abs(scale) if not missing and math.isfinite(r) else None
            return x, y, z, missing, residual

        count = sum(sample(f, m)[3] for f in range(frames) for m in range(points))
        print(f'// {path}: processor {c.processor}, scale {scale!r}, frames {frames}, '
              f'markers {points}, first {first}, missing {count}')
        print(f'//   labels[0] {c.labels()[0]!r}, labels[-1] {c.labels()[points - 1]!r}')
        spots = [(0, 0), (frames // 2, points // 2), (frames - 1, points - 1), (frames // 2, 0)]
        first_missing = next(((f, m) for f in range(frames) for m in range(points)
                              if sample(f, m)[3]), None)
        for f, m in spots:
            x, y, z, missing, residual = sample(f, m)
            print(f'    {{{f}, {m}, {x!r}, {y!r}, {z!r}}},' +
                  ('  // missing' if missing else f'  // residual {residual!r}'))
        if first_missing:
            print(f'    // first missing sample: frame {first_missing[0]}, marker {first_missing[1]}')
        print('    // missing samples per marker:',
              [sum(sample(f, m)[3] for f in range(frames)) for m in range(points)])


if __name__ == '__main__':
    main()
