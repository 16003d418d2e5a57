#!/usr/bin/env python3
"""Design study: a BON tree centred on the volume. The tree splits at powers of two from the
origin, so a volume's half n/2 falls just past a split when n is a little over a power of two
(neghip: 66 = 64 + 2), and a 1/8 region then touches the pages on both sides of the split. If the
grid were shifted by pad = 2^ceil(log2(n/2)) - floor(n/2) samples on each axis, the tree's split
would fall exactly at the volume's half, and every 1/8 region [0, n/2) or [n/2, n) per axis would
be made of whole pages (the root's height never grows: pad + n <= 2^R).

This script emulates that layout with the current format: it writes the volume into a larger grid
with `pad` zero samples before it on each axis, compresses that (`--dims`, `--type`, and for lossy
bounds the error scaled so that the absolute bound is the original's), decodes each of the eight
1/8 regions of the original volume (shifted by pad) and prints the file size over the file of the
unpadded volume, and the mean and largest share of the file a region decode reads. The padded
file codes the zero samples too (as pruned constant nodes), so its size over-estimates what a
format with a stored origin offset would cost.

    bench/aligned_reads.py BUILD_DIR [DATA_DIR] [--write]   (DATA_DIR: $MDT_DATA or ../shared/data)
    bench/aligned_reads.py BUILD_DIR --synthetic [--write]

The shared volumes are tried at the automatic page height and at heights 6 and 5; --synthetic
takes the generated volumes of bench/corner_reads.py --synthetic at the automatic height.
--write writes bench/results/aligned_reads.md (aligned_reads_synthetic.md).
"""
import math
import os
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scriptrun import run, run_json, write_results  # noqa: E402
from corner_reads import SYNTHETIC  # noqa: E402

VOLUMES = [("HeadMRVolume", (48, 62, 42), "u8"), ("neghip", (66, 66, 66), "u8"), ("ironProt", (68, 68, 68), "u8"),
           ("bolt", (70, 123, 66), "u8"), ("headsq_quarter", (64, 64, 93), "i16"), ("hydrogen", (64, 64, 64), "f32"),
           ("frogtissue_crop", (256, 256, 128), "u8")]
FMT = {"u8": ("B", 1), "i16": ("h", 2), "f32": ("f", 4)}
SYNTH_INTRO = ("The study above on the generated volumes of corner_reads_synthetic.md (automatic page "
               "height on both sides). ")

INTRO = (
    "A BON tree splits at powers of two from the origin; this study shifts the grid so that its "
    "split falls at the volume's half on every axis (pad = 2^ceil(log2(n/2)) - floor(n/2) zero "
    "samples before the volume; the root's height never grows), emulated with today's format by "
    "compressing the zero-padded grid. `padded / plain`: that file over the plain file at the same "
    "absolute bound (the zeros are coded too, as pruned constant nodes, so this over-estimates a "
    "stored origin offset); the reads are each of the eight 1/8 regions of the original volume, "
    "bytes_read over the padded file. `plain` columns: the same reads of the plain file. The issue "
    "4 budget: a 1/8 region reads <= 30 %, page independence <= 15 %.")


def pstdev(vals):
    m = math.fsum(vals) / len(vals)
    return math.sqrt(math.fsum((v - m) * (v - m) for v in vals) / len(vals))


def corners(tool, mdt, out, dims, offs, size):
    reads = []
    for c in range(8):
        reg = ",".join(("%d:%d" % (o + n // 2, o + n)) if (c >> j) & 1 else ("%d:%d" % (o, o + n // 2))
                       for j, (n, o) in enumerate(zip(dims, offs)))
        reads.append(run_json([tool, "decompress", mdt, out, "--region", reg, "--json"])["bytes_read"] / size)
    return reads


def main():
    args = [a for a in sys.argv[1:] if a != "--write"]
    write = len(args) < len(sys.argv) - 1
    if not args:
        sys.exit(__doc__)
    tool = os.path.join(args[0], "bin", "mdtcodec")
    data = args[1] if len(args) > 1 and args[1] != "--synthetic" else os.environ.get(
        "MDT_DATA", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data"))
    tmp = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mdt-aligned-reads-%d" % os.getpid())
    os.makedirs(tmp, exist_ok=True)
    padded, plain, out = (os.path.join(tmp, f) for f in ("padded.raw", "plain.mdt", "out.raw"))
    mdt = os.path.join(tmp, "padded.mdt")
    lines = ["| volume | bound | pad | plain: pages | plain: worst corner | padded: P | padded: pages | "
             "padded / plain | padded: corners mean | padded: worst corner |",
             "|---|---|---|--:|--:|--:|--:|--:|--:|--:|"]
    for l in lines:
        print(l)
    synthetic = len(args) > 1 and args[1] == "--synthetic"
    if synthetic:
        gen = os.path.join(tmp, "gen.nhdr")
        todo = [("%s %s %s" % (kind, typ, "×".join(map(str, dims))), dims, typ, (kind, gen))
                for kind, typ, dims in SYNTHETIC]
    else:
        todo = [(name, dims, typ, None) for name, dims, typ in VOLUMES]
    for name, dims, typ, synth in todo:
        if synth:
            run([tool, "synth", synth[0], synth[1], "--size", ",".join(map(str, dims)), "--type", typ, "-q"])
            src = synth[1]
            raw = open(src[:-5] + ".raw", "rb").read()
        else:
            src = os.path.join(data, name + ".nhdr")
            raw = open(os.path.join(data, name + ".raw"), "rb").read()
        code, sz = FMT[typ]
        offs = []
        for n in dims:
            p2 = 1
            while p2 < n // 2:
                p2 *= 2
            offs.append(p2 - n // 2)
        nx, ny, nz = dims
        X, Y, Z = (n + o for n, o in zip(dims, offs))
        grid = bytearray(X * Y * Z * sz)
        for z in range(nz):
            for y in range(ny):
                s = (z * ny + y) * nx * sz
                d = (((z + offs[2]) * Y + y + offs[1]) * X + offs[0]) * sz
                grid[d:d + nx * sz] = raw[s:s + nx * sz]
        with open(padded, "wb") as f:
            f.write(grid)
        vals = struct.unpack("<%d%s" % (len(raw) // sz, code), raw)
        s_plain = pstdev(vals)
        s_pad = pstdev(list(vals) + [0] * (X * Y * Z - len(vals)))
        for err in ("0", "0.01"):
            p = run_json([tool, "compress", "--error", err, src, plain, "--json"])
            pr = corners(tool, plain, out, dims, [0, 0, 0], p["output_bytes"])
            e2 = "0" if err == "0" else repr(float(err) * s_plain / s_pad)
            for P in ((0,) if synthetic else (0, 6, 5)):
                d = run_json([tool, "compress", "--error", e2, "--page-height", str(P), padded, mdt,
                              "--dims", "%d,%d,%d" % (X, Y, Z), "--type", typ, "--json"])
                reads = corners(tool, mdt, out, dims, offs, d["output_bytes"])
                lines.append("| %s | %s | %s | %d | %.1f %% | %s | %d | %.3f | %.1f %% | %.1f %% |" % (
                    name, "lossless" if err == "0" else "0.01σ", ",".join(map(str, offs)), p["pages"],
                    100 * max(pr), "auto (%d)" % d["page_height"] if P == 0 else str(P), d["pages"],
                    d["output_bytes"] / p["output_bytes"], 100 * sum(reads) / 8, 100 * max(reads)))
                print(lines[-1], flush=True)
    if synthetic:
        lines.append("")
        rows = [l.split("|") for l in lines[2:] if l.startswith("|")]
        worst_plain = [float(r[5].strip(" %")) for r in rows]
        worst_pad = [float(r[10].strip(" %")) for r in rows]
        growth = sorted(float(r[8]) for r in rows)
        lines.append("worst corner over 30 %%: %d of %d rows plain, %d padded; padded / plain %.3f–%.3f "
                     "(median %.3f)" % (sum(w > 30 for w in worst_plain), len(rows), sum(w > 30 for w in worst_pad),
                                        growth[0], growth[-1], growth[len(growth) // 2]))
        print(lines[-1])
        for f in (gen, gen[:-5] + ".raw"):
            if os.path.exists(f):
                os.remove(f)
    for f in (padded, plain, out, mdt):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)
    if write and synthetic:
        write_results("aligned_reads_synthetic.md", "Design study: a BON tree centred on generated volumes",
                      "bench/aligned_reads.py build --synthetic", SYNTH_INTRO + INTRO, lines)
    elif write:
        write_results("aligned_reads.md", "Design study: a BON tree centred on the volume",
                      "bench/aligned_reads.py build", INTRO, lines)


if __name__ == "__main__":
    main()
