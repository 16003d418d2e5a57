#!/usr/bin/env python3
"""Issue 4 speed target, in memory: runs `mdt_bench --benchmark_filter=BM_Speed` (bench/
bench_speed.cpp) once and writes bench/results/speed_library.{md,json}: per 256^3-class volume,
bound and encoder effort, the ratio and the median encode / decode MB/s of 3 repetitions, next
to zstd -3 and -19 measured in the same run on the same bytes; and coarse decodes and
traversals on one thread and on all.

    bench/tables/speed_library.py BUILD_DIR      (make speed)
"""
import datetime
import os
import platform

from benchrun import RESULTS, bench_section


def median_rows(bench_json):
    """name (without the aggregate suffix) -> (MB/s, counters) of the median aggregate."""
    out = {}
    for b in bench_json["benchmarks"]:
        if b.get("aggregate_name") != "median":
            continue
        name = b["run_name"].split("/iterations:")[0].split("/min_time:")[0]
        out[name] = (b.get("bytes_per_second", 0) / 1e6, b)
    return out


def main():
    # Repetitions run in random order across all rows, so a slow phase of the machine
    # spreads over every row instead of the first ones.
    data, commit = bench_section("speed_library.py", "library", "BM_Speed", "speed_library",
                                 ["--benchmark_enable_random_interleaving=true"])
    rows = median_rows(data)
    vols = []
    for name in rows:
        v = name.split("/")[1]
        if v not in vols:
            vols.append(v)
    L = ["# Library speed (issue 4 target: encode >= 60 MB/s, decode >= 120 MB/s, one core)", "",
         "In memory (`mdt::encode`, `Reader::open_memory` + `decode`), one thread but `fast-threads`, L-infinity bounds, "
         "voxel mean model, default options but the encoder effort; `-streams`: `--entropy streams "
         "--lzma-preset -1` (decode-oriented). Median of 3 repetitions, run in random order across all rows; MB/s = "
         "native bytes (10^6) / second. zstd rows: the same bytes in the same run. "
         "`size vs best`: this file over the `best` file of the same bound. `fast-threads`: `fast` "
         "with `threads = 0` for the encode and the decode (one per hardware thread: %d here; the "
         "same file as `fast`)." % (os.cpu_count() or 1), "",
         "Run: `%s` at commit %s on %s, %s." % (" ".join(["bench/tables/speed_library.py", "build"]), commit,
                                                  platform.node() or "?", datetime.date.today().isoformat()),
         "", "| volume | bound | effort | ratio | size vs best | encode MB/s | decode MB/s |",
         "|---|---|---|--:|--:|--:|--:|"]
    for v in vols:
        for lvl in ("3", "19"):
            e = rows.get("BM_Speed_Baseline_Encode/%s/zstd%s" % (v, lvl))
            d = rows.get("BM_Speed_Baseline_Decode/%s/zstd%s" % (v, lvl))
            if e and d:
                L.append("| %s | lossless | zstd -%s | %.2f | | %.1f | %.1f |" % (v, lvl, e[1]["ratio"], e[0], d[0]))
        for bound in ("lossless", "e0.01", "e0.1"):
            best = rows.get("BM_Speed_Encode/%s/%s/best" % (v, bound))
            for eff in ("fast", "balanced", "best", "fast-streams", "balanced-streams", "fast-threads"):
                e = rows.get("BM_Speed_Encode/%s/%s/%s" % (v, bound, eff))
                d = rows.get("BM_Speed_Decode/%s/%s/%s" % (v, bound, eff))
                if not e or not d:
                    continue
                rel = best[1]["ratio"] / e[1]["ratio"] if best else float("nan")
                label = bound if bound == "lossless" else bound[1:] + "σ"
                L.append("| %s | %s | %s | %.2f | %.3f | %.1f | %.1f |" % (v, label, eff, e[1]["ratio"], rel, e[0], d[0]))
    L += ["", "## Coarse decodes and traversals on threads", "",
          "The `fast` 0.01σ file walked at 0.05σ: `Reader::decode` with `error = 0.05` and `mdt::traverse` "
          "with `error = 0.05` (nodes handed to a callback that keeps nothing), on one thread and on one per "
          "hardware thread (pages listed by a dry run of the walk, then decoded side by side). Wall-time "
          "medians of 3; MB/s of native samples.", "",
          "| volume | walk | 1 thread MB/s | all threads MB/s | speed-up |", "|---|---|--:|--:|--:|"]
    for v in vols:
        for walk, label in (("CoarseDecode", "decode"), ("Traverse", "traverse")):
            one = rows.get("BM_Speed_%s/%s/e0.01/coarse0.05/threads1" % (walk, v))
            allt = rows.get("BM_Speed_%s/%s/e0.01/coarse0.05/threads0" % (walk, v))
            if one and allt and one[0] > 0:
                L.append("| %s | %s | %.1f | %.1f | %.2f× |" % (v, label, one[0], allt[0], allt[0] / one[0]))
    L += ["", "## Warm frames under a page-cache budget", "",
          "A viewer's warm frames of the `fast` 0.01σ file at 0.01σ (`keep_page_cache`), turning between four "
          "view directions: every page kept, and the cache held to a quarter of that "
          "(`page_cache_bytes`; the pages it dropped are decoded again each frame). Wall-time medians of 3.", "",
          "| volume | cache | frame ms | cached MB | pages decoded per frame |", "|---|---|--:|--:|--:|"]
    for v in vols:
        for cache, label in (("cache0", "all pages"), ("cache_quarter", "a quarter")):
            w = rows.get("BM_Speed_WarmTraverse/%s/e0.01/%s" % (v, cache))
            if w:
                L.append("| %s | %s | %.0f | %.1f | %.0f |" % (v, label, w[1]["real_time"], w[1]["cached_MB"],
                                                              w[1]["pages_per_frame"]))
    with open(os.path.join(RESULTS, "speed_library.md"), "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
