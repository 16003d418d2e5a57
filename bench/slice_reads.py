#!/usr/bin/env python3
"""Random access in time: what share of a 4-D file a 3-D view reads. For a series from
`mdtcodec synth blobs4d` (64x64x64x32 f32 by default), compress at each bound (lossless, L-inf
0.01 and 0.1 sigma) and page height (automatic, then 4 and 3), then decode every time step with
`decompress --slice t=K --json` and one z plane with `--slice z=K`, and print the file size and
the mean and largest share of the file (bytes_read over the file size) a time step reads.

    bench/slice_reads.py BUILD_DIR [X,Y,Z,T]
"""
import json
import os
import subprocess
import sys


def run(args):
    return json.loads(subprocess.run(args, capture_output=True, text=True, check=True).stdout)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    tool = os.path.join(sys.argv[1], "bin", "mdtcodec")
    size = sys.argv[2] if len(sys.argv) > 2 else "64,64,64,32"
    dims = [int(s) for s in size.split(",")]
    tmp = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mdt-slice-reads-%d" % os.getpid())
    os.makedirs(tmp, exist_ok=True)
    src, out, raw = (os.path.join(tmp, f) for f in ("series.nhdr", "series.mdt", "view.raw"))
    subprocess.run([tool, "synth", "blobs4d", src, "--size", size, "-q"], check=True)
    print("| series | bound | P | pages | bytes | time step: mean | time step: largest | z plane |")
    print("|---|---|--:|--:|--:|--:|--:|--:|")
    for err, label in (("0", "lossless"), ("0.01", "0.01σ"), ("0.1", "0.1σ")):
        for P in (0, 4, 3):
            d = run([tool, "compress", "--error", err, "--page-height", str(P), src, out, "--json"])
            reads = [run([tool, "decompress", out, raw, "--slice", "t=%d" % t, "--json"])["bytes_read"]
                     / d["output_bytes"] for t in range(dims[3])]
            zr = run([tool, "decompress", out, raw, "--slice", "z=%d" % (dims[2] // 2), "--json"])["bytes_read"]
            print("| blobs4d f32 %s | %s | %s | %d | %d | %.1f %% | %.1f %% | %.1f %% |" % (
                "×".join(map(str, dims)), label, str(P) if P else "auto (%d)" % d["page_height"], d["pages"],
                d["output_bytes"], 100 * sum(reads) / len(reads), 100 * max(reads), 100 * zr / d["output_bytes"]),
                flush=True)
    for f in (src, out, raw, src[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)


if __name__ == "__main__":
    main()
