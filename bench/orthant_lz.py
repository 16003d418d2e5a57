#!/usr/bin/env python3
"""What splitting a volume costs a general-purpose LZ coder, independent of mdt: `xz -9e`
(Python's lzma, raw LZMA2 at preset 9e, the smaller of lc/lp/pb = 3/0/2 and 0/0/0) on the
native bytes of the whole volume, of its two halves along each axis, and of its eight orthants
([0, n/2) or [n/2, n) per axis), each part coded alone. Parts lose the matches they share with
the rest (a repeating structure, a mirror symmetry), so the sums over the whole estimate what
page independence costs any coder of that kind. 3-D raw NRRD volumes (.nhdr with a detached
.raw, encoding raw); without arguments every 3-D volume of ../shared/data ($MDT_DATA). --write
also writes bench/results/orthant_lz.md (make tables, section 'lz').

    bench/orthant_lz.py [--write] [VOLUME.nhdr ...]
"""
import glob
import lzma
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import nhdr_fields, shared_data, write_results  # noqa: E402

TYPES = {"uchar": 1, "unsigned char": 1, "uint8": 1, "uint8_t": 1, "char": 1, "signed char": 1, "int8": 1,
         "short": 2, "int16": 2, "ushort": 2, "unsigned short": 2, "uint16": 2,
         "int": 4, "int32": 4, "uint": 4, "unsigned int": 4, "uint32": 4, "float": 4, "double": 8}


def read_nhdr(path):
    fields = nhdr_fields(path)
    if fields.get("encoding", "raw") != "raw":
        sys.exit("orthant_lz: %s: only raw encoding is supported" % path)
    dims = [int(x) for x in fields["sizes"].split()]
    if len(dims) != 3:
        return None
    size = TYPES.get(fields["type"].lower())
    if size is None:
        sys.exit("orthant_lz: %s: unknown type '%s'" % (path, fields["type"]))
    data = os.path.join(os.path.dirname(path), fields["data file"])
    with open(data, "rb") as f:
        raw = f.read()
    if len(raw) != dims[0] * dims[1] * dims[2] * size:
        sys.exit("orthant_lz: %s: %d bytes, expected %d" % (data, len(raw), dims[0] * dims[1] * dims[2] * size))
    return dims, size, raw


def xz(b):
    def one(lc, pb):
        f = [{"id": lzma.FILTER_LZMA2, "preset": 9 | lzma.PRESET_EXTREME, "lc": lc, "lp": 0, "pb": pb}]
        return len(lzma.compress(b, format=lzma.FORMAT_RAW, filters=f))
    return min(one(3, 2), one(0, 0))


def part(raw, dims, size, lo, hi):
    X, Y = dims[0], dims[1]
    out = bytearray()
    for z in range(lo[2], hi[2]):
        for y in range(lo[1], hi[1]):
            o = ((z * Y + y) * X) * size
            out += raw[o + lo[0] * size:o + hi[0] * size]
    return bytes(out)


def mirror_axes(raw, dims, size):
    """The axes along which the volume equals its mirror image, sample for sample (bytes)."""
    X, Y, Z = dims
    row = X * size

    def sample_row(y, z):
        o = (z * Y + y) * row
        return raw[o:o + row]

    def reversed_row(r):
        return b"".join(r[i:i + size] for i in range(len(r) - size, -1, -size))

    found = []
    if all(sample_row(y, z) == reversed_row(sample_row(y, z)) for z in range(Z) for y in range(Y)):
        found.append("x")
    if all(sample_row(y, z) == sample_row(Y - 1 - y, z) for z in range(Z) for y in range(Y // 2)):
        found.append("y")
    if all(sample_row(y, z) == sample_row(y, Z - 1 - z) for z in range(Z // 2) for y in range(Y)):
        found.append("z")
    return found


def halves(n, split):
    return [(0, n // 2), (n // 2, n)] if split else [(0, n)]


def cost(raw, dims, size, split):
    total = 0
    for xr in halves(dims[0], split[0]):
        for yr in halves(dims[1], split[1]):
            for zr in halves(dims[2], split[2]):
                total += xz(part(raw, dims, size, (xr[0], yr[0], zr[0]), (xr[1], yr[1], zr[1])))
    return total


INTRO = ("What splitting a volume costs a general-purpose LZ coder, independent of mdt: `xz -9e` "
         "(raw LZMA2 at preset 9e, the smaller of lc/lp/pb 3/0/2 and 0/0/0) on the native bytes of the "
         "whole volume, then each part coded alone, summed, over the whole, minus 1: the two halves "
         "along one axis, and the eight orthants ([0, n/2) or [n/2, n) per axis). A part loses the "
         "matches it shares with the rest (a repeating structure, a mirror symmetry), so `orthants` "
         "estimates what eight independent pages cost any coder of that kind (mdt's own figure is the "
         "`8 alone` column of [random_access.md](random_access.md)). `mirror axes`: the axes along "
         "which the volume equals its mirror image exactly, sample for sample; where every axis is one, "
         "each orthant determines the whole volume, so a decode of any 1/8 region must read about "
         "as much as a coder that exploits the symmetry needs for all of it.")


def main():
    args = [a for a in sys.argv[1:] if a != "--write"]
    write = len(args) < len(sys.argv) - 1
    paths = args or sorted(glob.glob(os.path.join(shared_data(), "*.nhdr")))
    if not paths:
        sys.exit("orthant_lz: no volumes given and none in %s" % shared_data())
    lines = ["| volume | whole (bytes) | halves x | halves y | halves z | orthants | mirror axes |",
             "|---|--:|--:|--:|--:|--:|---|"]
    for l in lines:
        print(l)
    for path in paths:
        vol = read_nhdr(path)
        if vol is None:
            print("orthant_lz: %s is not 3-D, skipped" % path, file=sys.stderr)
            continue
        dims, size, raw = vol
        whole = xz(raw)
        row = [cost(raw, dims, size, s) / whole - 1 for s in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1))]
        mirrors = " ".join(mirror_axes(raw, dims, size)) or "none"
        lines.append("| %s | %d | %s | %s |" % (os.path.basename(path)[:-5], whole,
                                               " | ".join("%+.1f %%" % (100 * r) for r in row), mirrors))
        print(lines[-1])
    if write:
        write_results("orthant_lz.md", "What splitting a volume costs an LZ coder", "bench/orthant_lz.py", INTRO, lines)


if __name__ == "__main__":
    main()
