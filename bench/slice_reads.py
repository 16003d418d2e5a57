#!/usr/bin/env python3
"""Random access in time: what share of a 4-D file a 3-D view reads. For a series from
`mdtcodec synth blobs4d` (64x64x64x32 f32 by default), compress at each bound (lossless, L-inf
0.01 and 0.1 sigma) and page height (automatic, then 4 and 3), then decode every time step with
`decompress --slice t=K --json` and one z plane with `--slice z=K`, and print the file size and
the mean and largest share of the file (bytes_read over the file size) a time step reads.

    bench/slice_reads.py BUILD_DIR [X,Y,Z,T] [--write]

--write also writes the table to bench/results/slice_reads.md; `make tables` runs it as its
section 'slices'.
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import command_line, run, run_json, scratch, write_results  # noqa: E402

INTRO = (
    "Series: `mdtcodec synth blobs4d --size %s` (f32). Each row: the file from `mdtcodec compress "
    "--error E --page-height P` (auto = the default choice), then a decode of every time step "
    "(`decompress --slice t=K --json`, K = 0..%d) and of the plane z = %d (`--slice z=%d`); each "
    "decode's bytes_read over the file size.\n\n"
    "A page is a BON subtree of height P: 2^P samples on every axis, time included, and is decoded "
    "whole, so a time step reads every page that spans it; finer pages read less, for larger lossy "
    "files (each page's predictor starts afresh, and time is this series' best predictor). The "
    "design study of pages coded per time step is in random_access.md.")


def main():
    args, write, tool = command_line(__doc__)
    size = args[1] if len(args) > 1 else "64,64,64,32"
    dims = [int(s) for s in size.split(",")]
    tmp = scratch("slice-reads")
    src, out, raw = (os.path.join(tmp, f) for f in ("series.nhdr", "series.mdt", "view.raw"))
    run([tool, "synth", "blobs4d", src, "--size", size, "-q"])
    lines = ["| series | bound | P | pages | bytes | time step: mean | time step: largest | z plane |",
             "|---|---|--:|--:|--:|--:|--:|--:|"]
    for l in lines:
        print(l)
    for err, label in (("0", "lossless"), ("0.01", "0.01σ"), ("0.1", "0.1σ")):
        for P in (0, 4, 3):
            d = run_json([tool, "compress", "--error", err, "--page-height", str(P), src, out, "--json"])
            reads = [run_json([tool, "decompress", out, raw, "--slice", "t=%d" % t, "--json"])["bytes_read"]
                     / d["output_bytes"] for t in range(dims[3])]
            zr = run_json([tool, "decompress", out, raw, "--slice", "z=%d" % (dims[2] // 2), "--json"])["bytes_read"]
            lines.append("| blobs4d f32 %s | %s | %s | %d | %d | %.1f %% | %.1f %% | %.1f %% |" % (
                "×".join(map(str, dims)), label, str(P) if P else "auto (%d)" % d["page_height"], d["pages"],
                d["output_bytes"], 100 * sum(reads) / len(reads), 100 * max(reads), 100 * zr / d["output_bytes"]))
            print(lines[-1], flush=True)
    for f in (src, out, raw, src[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)
    if write:
        write_results("slice_reads.md", "Random access in time: 3-D views of a 4-D series",
                      "bench/slice_reads.py build", INTRO % (size, dims[3] - 1, dims[2] // 2, dims[2] // 2), lines)


if __name__ == "__main__":
    main()
