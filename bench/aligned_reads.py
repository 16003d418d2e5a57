#!/usr/bin/env python3
"""A BON tree centred on the volume (`mdtcodec compress --centred-tree`, the default,
format-spec §3.1) against the plain tree (`--plain-tree`, the paper's): the plain tree splits at powers of two from the origin, so a volume's
half falls just past a split when an extent is a little over a power of two (neghip: 66 = 64 +
2), and a 1/8 region then touches the pages on both sides of the split; the centred tree splits
every axis at its half first. For each volume and bound (lossless, L-inf 0.01 sigma), compress
both ways at the automatic page height (the shared volumes also at heights 6 and 5), decode
each of the eight 1/8 regions ([0, n/2) or [n/2, n) per axis) and print the file sizes and the
mean and largest share of the file a region decode reads (bytes_read over the file size).

    bench/aligned_reads.py BUILD_DIR [DATA_DIR] [--write]   (DATA_DIR: $MDT_DATA or ../shared/data)
    bench/aligned_reads.py BUILD_DIR --synthetic [--write]

--synthetic takes the generated volumes of bench/corner_reads.py --synthetic. --write writes
bench/results/aligned_reads.md (aligned_reads_synthetic.md); `make tables` runs both as its
section 'aligned'.
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scriptrun import command_line, run, run_json, scratch, shared_data, write_results  # noqa: E402
from corner_reads import SYNTHETIC  # noqa: E402

VOLUMES = [("HeadMRVolume", (48, 62, 42)), ("neghip", (66, 66, 66)), ("ironProt", (68, 68, 68)),
           ("bolt", (70, 123, 66)), ("headsq_quarter", (64, 64, 93)), ("hydrogen", (64, 64, 64)),
           ("embryo", (256, 256, 256)), ("frogtissue_crop", (256, 256, 128))]

INTRO = (
    "Each row: the file from `mdtcodec compress --error E --page-height P --plain-tree` (plain: the "
    "paper's tree) and with `--centred-tree` (centred, the default: the tree splits every axis at its "
    "half first, format-spec §3.1), "
    "and each of the eight 1/8 regions' decode (`decompress --region ... --json`: bytes_read over "
    "the file size). `pad`: the centred lattice's offset per axis (0: the plain tree already "
    "splits there). The issue 4 budget: a 1/8 region reads <= 30 %, page independence <= 15 %.")


def pads(dims):
    out = []
    for n in dims:
        half, upper = n // 2, n - n // 2
        p2 = 1
        while p2 < upper:
            p2 *= 2
        out.append(p2 - half if half > 0 else 0)
    return out


def corners(tool, mdt, out, dims, size):
    reads = []
    for c in range(8):
        reg = ",".join(("%d:%d" % (n // 2, n)) if (c >> j) & 1 else ("0:%d" % (n // 2)) for j, n in enumerate(dims))
        reads.append(run_json([tool, "decompress", mdt, out, "--region", reg, "--json"])["bytes_read"] / size)
    return reads


def main():
    args, write, tool = command_line(__doc__)
    synthetic = len(args) > 1 and args[1] == "--synthetic"
    data = args[1] if len(args) > 1 and not synthetic else shared_data()
    tmp = scratch("aligned-reads")
    plain, centred, out, gen = (os.path.join(tmp, f) for f in ("plain.mdt", "centred.mdt", "out.raw", "gen.nhdr"))
    lines = ["| volume | bound | pad | P | plain: pages | plain: bytes | plain: worst corner | centred: pages | "
             "centred: bytes | centred / plain | centred: corners mean | centred: worst corner |",
             "|---|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for l in lines:
        print(l)
    if synthetic:
        todo = [("%s %s %s" % (kind, typ, "×".join(map(str, dims))), dims, (kind, typ)) for kind, typ, dims in SYNTHETIC]
    else:
        todo = [(name, dims, None) for name, dims in VOLUMES]
    rows = []
    for name, dims, synth in todo:
        if synth:
            run([tool, "synth", synth[0], gen, "--size", ",".join(map(str, dims)), "--type", synth[1], "-q"])
            src = gen
        else:
            src = os.path.join(data, name + ".nhdr")
        for err in ("0", "0.01"):
            for P in ((0,) if synthetic or name in ("embryo", "frogtissue_crop") else (0, 6, 5)):
                base = [tool, "compress", "--error", err, "--page-height", str(P), src]
                p = run_json(base + [plain, "--plain-tree", "--json"])
                c = run_json(base + [centred, "--centred-tree", "--json"])
                pr = corners(tool, plain, out, dims, p["output_bytes"])
                cr = corners(tool, centred, out, dims, c["output_bytes"])
                rows.append((max(pr), max(cr), c["output_bytes"] / p["output_bytes"]))
                lines.append("| %s | %s | %s | %s | %d | %d | %.1f %% | %d | %d | %.3f | %.1f %% | %.1f %% |" % (
                    name, "lossless" if err == "0" else "0.01σ", ",".join(map(str, pads(dims))),
                    "auto (%d / %d)" % (p["page_height"], c["page_height"]) if P == 0 else str(P),
                    p["pages"], p["output_bytes"], 100 * max(pr), c["pages"], c["output_bytes"],
                    c["output_bytes"] / p["output_bytes"], 100 * sum(cr) / 8, 100 * max(cr)))
                print(lines[-1], flush=True)
    lines.append("")
    auto = rows if synthetic else [r for r, l in zip(rows, lines[2:]) if "auto" in l]
    growth = sorted(r[2] for r in auto)
    lines.append("automatic page height: worst corner over 30 %% in %d of %d rows plain, %d centred; centred / "
                 "plain %.3f–%.3f (median %.3f)" % (sum(r[0] > 0.30 for r in auto), len(auto),
                                                    sum(r[1] > 0.30 for r in auto), growth[0], growth[-1],
                                                    growth[len(growth) // 2]))
    print(lines[-1])
    for f in (plain, centred, out, gen, gen[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)
    if write:
        if synthetic:
            write_results("aligned_reads_synthetic.md", "The centred tree on generated volumes of awkward sizes",
                          "bench/aligned_reads.py build --synthetic", INTRO, lines)
        else:
            write_results("aligned_reads.md", "The centred tree against the plain one",
                          "bench/aligned_reads.py build", INTRO, lines)


if __name__ == "__main__":
    main()
