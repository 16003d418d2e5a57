#!/usr/bin/env python3
"""Random access at every page height, by the command line: for each shared volume and bound
(lossless, L-inf 0.01 sigma), compress with --page-height P (0 = automatic), then decode each of
the eight 1/8 regions of the volume halved on every axis ([0, n/2) or [n/2, n) per axis) and
print the file size and the mean, largest and [0, n/2)-corner share of the file the region
decode reads (`decompress --region ... --json`: bytes_read over the file size).

    bench/corner_reads.py BUILD_DIR [DATA_DIR] [--write]  (DATA_DIR: $MDT_DATA or ../shared/data)
    bench/corner_reads.py BUILD_DIR --synthetic [--write]

--synthetic does the same at the automatic page height, without and with `--page-budget 10`
(finer pages while the file grows at most 10 %), on volumes `mdtcodec synth` generates, at
extents chosen to fall awkwardly on the BON tree's power-of-two splits (halves just past or short
of a split), to see how far the shared volumes' results carry to volumes of other sizes.
--write also writes the table to bench/results/corner_reads.md (corner_reads_synthetic.md);
`make tables` runs both as its section 'corners'.
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import command_line, run, run_json, scratch, shared_data, write_results  # noqa: E402

VOLUMES = [("HeadMRVolume", (48, 62, 42)), ("neghip", (66, 66, 66)), ("ironProt", (68, 68, 68)),
           ("bolt", (70, 123, 66)), ("frogtissue_crop", (256, 256, 128))]


# Generated volumes: (kind, sample type, extents). 96 and 130 halve to 48 and 65 (inside a 64-sample
# page, or just past one); 100, 150, 200, 257 and 300 fall between splits in different ways.
SYNTHETIC = [(kind, typ, dims) for kind, typ in (("marschner-lobb", "i16"), ("blobs", "u8"), ("labels", "u8"))
             for dims in ((96, 96, 96), (130, 130, 130), (100, 150, 200), (257, 190, 150), (300, 300, 120))]

INTRO_SHARED = (
    "Whole files from `mdtcodec compress --page-height P` (auto = the default choice); each region "
    "decode's bytes_read over the file. The issue 4 budget: a 1/8 region reads <= 30 %, page "
    "independence <= 15 % (the one-page file is P = root, in random_access.md).")
INTRO_SYNTHETIC = (
    "Volumes from `mdtcodec synth` (Marschner–Lobb i16, Gaussian blobs u8, a label map u8) at extents "
    "whose halves fall just past, short of or between the BON tree's power-of-two splits. Each row: "
    "the file at the automatic page height, then with `--page-budget 10` (finer pages while the file "
    "grows at most 10 %; the height laid out in brackets); each of the eight 1/8 regions' decode reads "
    "(bytes_read over the file). The issue 4 budget: a 1/8 region reads <= 30 %.")


def corner_row(tool, src, dims, err, P, out, raw, name, lines, budget=0):
    d = run_json([tool, "compress", "--error", err, "--page-height", str(P), "--page-budget", str(budget),
                  src, out, "--json"])
    size = d["output_bytes"]
    reads = []
    for c in range(8):
        reg = ",".join(("%d:%d" % (n // 2, n)) if (c >> j) & 1 else ("0:%d" % (n // 2))
                       for j, n in enumerate(dims))
        q = run_json([tool, "decompress", out, raw, "--region", reg, "--json"])
        reads.append(q["bytes_read"] / size)
    label = str(P) if P else ("auto (%d)" % d["page_height"] if not budget else
                              "budget %g %% (%d)" % (budget, d["page_height"]))
    lines.append("| %s | %s | %s | %d | %d | %.1f %% | %.1f %% | %.1f %% |" % (
        name, "lossless" if err == "0" else "0.01σ", label, d["pages"], size,
        100 * sum(reads) / 8, 100 * max(reads), 100 * reads[0]))
    print(lines[-1], flush=True)
    return size, sum(reads) / 8, max(reads)


def main():
    args, write, tool = command_line(__doc__)
    synthetic = len(args) > 1 and args[1] == "--synthetic"
    data = args[1] if len(args) > 1 and not synthetic else shared_data()
    tmp = scratch("corner-reads")
    out, raw = os.path.join(tmp, "c.mdt"), os.path.join(tmp, "c.raw")
    gen = os.path.join(tmp, "g.nhdr")
    lines = ["| volume | bound | P | pages | bytes | corners mean | worst corner | [0, n/2) |",
             "|---|---|--:|--:|--:|--:|--:|--:|"]
    for l in lines:
        print(l)
    if synthetic:
        rows = {0: [], 10: []}
        for kind, typ, dims in SYNTHETIC:
            run([tool, "synth", kind, gen, "--size", ",".join(map(str, dims)), "--type", typ, "-q"])
            name = "%s %s %s" % (kind, typ, "×".join(map(str, dims)))
            for err in ("0", "0.01"):
                for budget in (0, 10):
                    rows[budget].append(corner_row(tool, gen, dims, err, 0, out, raw, name, lines, budget))
        lines.append("")
        for budget, rs in rows.items():
            growth = sorted(b[0] / a[0] for a, b in zip(rows[0], rs))
            lines.append("%s: corners mean %.1f–%.1f %% (median %.1f %%), worst corner over 30 %% in %d of %d "
                         "rows, file / automatic %.3f–%.3f" % (
                             "automatic page height" if budget == 0 else "--page-budget %d" % budget,
                             100 * min(r[1] for r in rs), 100 * max(r[1] for r in rs),
                             100 * sorted(r[1] for r in rs)[len(rs) // 2], sum(r[2] > 0.30 for r in rs), len(rs),
                             growth[0], growth[-1]))
            print(lines[-1])
    else:
        for vol, dims in VOLUMES:
            src = os.path.join(data, vol + ".nhdr")
            for err in ("0", "0.01"):
                for P in ([0, 5, 6] if vol == "frogtissue_crop" else [0, 3, 4, 5, 6]):
                    corner_row(tool, src, dims, err, P, out, raw, vol, lines)
    for f in (out, raw, gen, gen[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)
    if write:
        if synthetic:
            write_results("corner_reads_synthetic.md", "Random access on generated volumes of awkward sizes",
                          "bench/corner_reads.py build --synthetic", INTRO_SYNTHETIC, lines)
        else:
            write_results("corner_reads.md", "Random access at every page height", "bench/corner_reads.py build",
                          INTRO_SHARED, lines)


if __name__ == "__main__":
    main()
