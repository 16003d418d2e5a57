#!/usr/bin/env python3
"""Random access at every page height, by the command line: for each shared volume and bound
(lossless, L-inf 0.01 sigma), compress with --page-height P (0 = automatic), then decode each of
the eight 1/8 regions of the volume halved on every axis ([0, n/2) or [n/2, n) per axis) and
print the file size and the mean, largest and [0, n/2)-corner share of the file the region
decode reads (`decompress --region ... --json`: bytes_read over the file size).

    bench/corner_reads.py BUILD_DIR [DATA_DIR]     (DATA_DIR defaults to ../shared/data)
"""
import json
import os
import subprocess
import sys

VOLUMES = [("HeadMRVolume", (48, 62, 42)), ("neghip", (66, 66, 66)), ("ironProt", (68, 68, 68)),
           ("bolt", (70, 123, 66)), ("frogtissue_crop", (256, 256, 128))]


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    tool = os.path.join(sys.argv[1], "bin", "mdtcodec")
    data = sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
    tmp = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mdt-corner-reads-%d" % os.getpid())
    os.makedirs(tmp, exist_ok=True)
    out, raw = os.path.join(tmp, "c.mdt"), os.path.join(tmp, "c.raw")
    print("| volume | bound | P | pages | bytes | corners mean | worst corner | [0, n/2) |")
    print("|---|---|--:|--:|--:|--:|--:|--:|")
    for vol, dims in VOLUMES:
        src = os.path.join(data, vol + ".nhdr")
        for err in ("0", "0.01"):
            for P in ([0, 5, 6] if vol == "frogtissue_crop" else [0, 3, 4, 5, 6]):
                r = subprocess.run([tool, "compress", "--error", err, "--page-height", str(P), src, out, "--json"],
                                   capture_output=True, text=True, check=True)
                d = json.loads(r.stdout)
                size = d["output_bytes"]
                reads = []
                for c in range(8):
                    reg = ",".join(("%d:%d" % (n // 2, n)) if (c >> j) & 1 else ("0:%d" % (n // 2))
                                   for j, n in enumerate(dims))
                    q = subprocess.run([tool, "decompress", out, raw, "--region", reg, "--json"],
                                       capture_output=True, text=True, check=True)
                    reads.append(json.loads(q.stdout)["bytes_read"] / size)
                print("| %s | %s | %s | %d | %d | %.1f %% | %.1f %% | %.1f %% |" % (
                    vol, "lossless" if err == "0" else "0.01σ", "auto" if P == 0 else str(P), d["pages"], size,
                    100 * sum(reads) / 8, 100 * max(reads), 100 * reads[0]), flush=True)
    for f in (out, raw):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)


if __name__ == "__main__":
    main()
