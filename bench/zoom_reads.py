#!/usr/bin/env python3
"""Decode only what is drawn: what a close-up view reads. For each volume, compress with the
default options (lossless and L-inf 0.01 sigma), then render it with `mdtrender --json` at
512x512, view 30,20, zoom 1, 2, 4 and 8, about the volume's centre and about the point a
quarter of the way along each axis, and print the pages decoded, the share of the file read
(bytes_read over the file), the nodes drawn, and the frame times.

    bench/zoom_reads.py BUILD_DIR [--write]

Volumes: embryo and frogtissue_crop from ../shared/data ($MDT_DATA) when present, and a
generated Marschner-Lobb 128^3 (always). --write also writes the table to
bench/results/zoom_reads.md; `make tables` runs it as its section 'zoom'.
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import command_line, run, run_json, scratch, shared_data, write_results  # noqa: E402

INTRO = (
    "Each row: the file from `mdtcodec compress --error E` (default options), rendered by "
    "`mdtrender IN.mdt -o OUT.png --size 512 --view 30,20 --zoom Z [--focus X,Y,Z] --frames 3 "
    "--json` at traversal error 0 (the standard image: every node down to the file's leaves). "
    "`focus`: the point drawn at the image centre, the volume's centre or the point a quarter of "
    "the way along each axis. The camera's clipping test (paper §5 item 8) skips every node whose "
    "projection misses the image, so the pages below it are never decoded: `pages` and `read` "
    "(bytes_read over the file, header and page index included) are what the frame needed. "
    "`cold ms`: the first frame, with its page decodes; `warm ms`: the median of the 3 frames "
    "after it (decoded pages kept); pages decode on one thread (`-T 1`, the default), and llvmpipe "
    "rasterizes with its own threads, on this 2-core machine.")


def main():
    args, write, tool = command_line(__doc__)
    render = os.path.join(args[0], "bin", "mdtrender")
    tmp = scratch("zoom-reads")
    vols = []
    data = shared_data()
    for name in ("embryo", "frogtissue_crop"):
        p = os.path.join(data, name + ".nhdr")
        if os.path.exists(p):
            vols.append((name, p))
        else:
            print("skipping %s: %s not found" % (name, p), file=sys.stderr)
    ml = os.path.join(tmp, "ml.nhdr")
    run([tool, "synth", "marschner-lobb", ml, "--size", "128", "-q"])
    vols.append(("marschner_lobb_128", ml))
    out, png = os.path.join(tmp, "v.mdt"), os.path.join(tmp, "v.png")
    lines = ["| volume | bound | zoom | focus | pages | read | nodes drawn | cold ms | warm ms |",
             "|---|---|--:|---|--:|--:|--:|--:|--:|"]
    for l in lines:
        print(l)
    for name, path in vols:
        for err, label in (("0", "lossless"), ("0.01", "0.01σ")):
            d = run_json([tool, "compress", "--error", err, path, out, "--json"])
            dims = run_json([tool, "info", out, "--json"])["dims"]
            quarter = ",".join("%g" % (n / 4) for n in dims[:3])
            for focus_label, focus in (("centre", None), ("quarter (%s)" % quarter, quarter)):
                for zoom in (1, 2, 4, 8):
                    if focus and zoom == 1:
                        continue  # the whole volume is in view at zoom 1 wherever the focus is
                    cmd = [render, out, "-o", png, "--size", "512", "--view", "30,20", "--zoom", str(zoom),
                           "--frames", "3", "--json"]
                    if focus:
                        cmd += ["--focus", focus]
                    r = run_json(cmd)
                    lines.append("| %s | %s | %d | %s | %d / %d | %.1f %% | %d | %.0f | %.0f |" % (
                        name, label, zoom, focus_label, r["pages_decoded"], d["pages"],
                        100.0 * r["bytes_read"] / r["file_bytes"], r["nodes_drawn"], r["cold_ms"],
                        r["render_ms"]))
                    print(lines[-1], flush=True)
    for f in (out, png, ml, ml[:-5] + ".raw"):
        if os.path.exists(f):
            os.remove(f)
    os.rmdir(tmp)
    if write:
        write_results("zoom_reads.md", "Close-up views: what a zoomed frame decodes",
                      "bench/zoom_reads.py build", INTRO, lines)


if __name__ == "__main__":
    main()
