#!/usr/bin/env python3
"""Random access at every page height, by the command line: for each shared volume and bound
(lossless, L-inf 0.01 sigma), compress with --page-height P (0 = automatic), then decode each of
the eight 1/8 regions of the volume halved on every axis ([0, n/2) or [n/2, n) per axis) and
print the file size and the mean, largest and [0, n/2)-corner share of the file the region
decode reads (`decompress --region ... --json`: bytes_read over the file size).

    bench/corner_reads.py BUILD_DIR [DATA_DIR]     (DATA_DIR defaults to ../shared/data)
    bench/corner_reads.py BUILD_DIR --synthetic

--synthetic does the same at the automatic page height, without and with `--page-budget 10`
(finer pages while the file grows at most 10 %), on volumes `mdtcodec synth` generates, at
extents chosen to fall awkwardly on the BON tree's power-of-two splits (halves just past or short
of a split), to see how far the shared volumes' results carry to volumes of other sizes.
"""
import json
import os
import subprocess
import sys

VOLUMES = [("HeadMRVolume", (48, 62, 42)), ("neghip", (66, 66, 66)), ("ironProt", (68, 68, 68)),
           ("bolt", (70, 123, 66)), ("frogtissue_crop", (256, 256, 128))]


# Generated volumes: (kind, sample type, extents). 96 and 130 halve to 48 and 65 (inside a 64-sample
# page, or just past one); 100, 150, 200, 257 and 300 fall between splits in different ways.
SYNTHETIC = [(kind, typ, dims) for kind, typ in (("marschner-lobb", "i16"), ("blobs", "u8"), ("labels", "u8"))
             for dims in ((96, 96, 96), (130, 130, 130), (100, 150, 200), (257, 190, 150), (300, 300, 120))]


def corner_row(tool, src, dims, err, P, out, raw, name, budget=0):
    r = subprocess.run([tool, "compress", "--error", err, "--page-height", str(P), "--page-budget", str(budget),
                        src, out, "--json"], capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    size = d["output_bytes"]
    reads = []
    for c in range(8):
        reg = ",".join(("%d:%d" % (n // 2, n)) if (c >> j) & 1 else ("0:%d" % (n // 2))
                       for j, n in enumerate(dims))
        q = subprocess.run([tool, "decompress", out, raw, "--region", reg, "--json"],
                           capture_output=True, text=True, check=True)
        reads.append(json.loads(q.stdout)["bytes_read"] / size)
    label = str(P) if P else ("auto (%d)" % d["page_height"] if not budget else
                              "budget %g %% (%d)" % (budget, d["page_height"]))
    print("| %s | %s | %s | %d | %d | %.1f %% | %.1f %% | %.1f %% |" % (
        name, "lossless" if err == "0" else "0.01σ", label, d["pages"], size,
        100 * sum(reads) / 8, 100 * max(reads), 100 * reads[0]), flush=True)
    return size, sum(reads) / 8, max(reads)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    tool = os.path.join(sys.argv[1], "bin", "mdtcodec")
    synthetic = len(sys.argv) > 2 and sys.argv[2] == "--synthetic"
    data = sys.argv[2] if len(sys.argv) > 2 and not synthetic else \
        os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
    tmp = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mdt-corner-reads-%d" % os.getpid())
    os.makedirs(tmp, exist_ok=True)
    out, raw = os.path.join(tmp, "c.mdt"), os.path.join(tmp, "c.raw")
    gen = os.path.join(tmp, "g.nhdr")
    print("| volume | bound | P | pages | bytes | corners mean | worst corner | [0, n/2) |")
    print("|---|---|--:|--:|--:|--:|--:|--:|")
    if synthetic:
        rows = {0: [], 10: []}
        for kind, typ, dims in SYNTHETIC:
            subprocess.run([tool, "synth", kind, gen, "--size", ",".join(map(str, dims)), "--type", typ, "-q"],
                           check=True)
            name = "%s %s %s" % (kind, typ, "×".join(map(str, dims)))
            for err in ("0", "0.01"):
                for budget in (0, 10):
                    rows[budget].append(corner_row(tool, gen, dims, err, 0, out, raw, name, budget))
        print()
        for budget, rs in rows.items():
            growth = sorted(b[0] / a[0] for a, b in zip(rows[0], rs))
            print("%s: corners mean %.1f–%.1f %% (median %.1f %%), worst corner over 30 %% in %d of %d rows, "
                  "file / automatic %.3f–%.3f" % (
                      "automatic page height" if budget == 0 else "--page-budget %d" % budget,
                      100 * min(r[1] for r in rs), 100 * max(r[1] for r in rs),
                      100 * sorted(r[1] for r in rs)[len(rs) // 2], sum(r[2] > 0.30 for r in rs), len(rs),
                      growth[0], growth[-1]))
    else:
        for vol, dims in VOLUMES:
            src = os.path.join(data, vol + ".nhdr")
            for err in ("0", "0.01"):
                for P in ([0, 5, 6] if vol == "frogtissue_crop" else [0, 3, 4, 5, 6]):
                    corner_row(tool, src, dims, err, P, out, raw, vol)
    for f in (out, raw, gen, gen[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)


if __name__ == "__main__":
    main()
