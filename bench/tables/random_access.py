#!/usr/bin/env python3
"""Issue 4 random-access budget: runs `mdt_bench --benchmark_filter=BM_Codec_Page(Cost|HeightSweep)/|BM_Predictive(Tiled|Sliced)Study/`
(bench/bench_codec.cpp, bench/bench_predictive.cpp) once and writes bench/results/random_access.{md,json}: per volume and
bound (lossless, L-inf 0.01 sigma), the share of the file a decode of the lower 1/8 region
[0, n/2) reads, what page independence and node records cost, what the region costs coded on
its own (the least any layout can read for it), the same figures at every page height, and the
design study of sub-page tiles with shared coarse levels on the 64^3-class volumes, and the
study of 4-D pages coded per time step.

    bench/tables/random_access.py BUILD_DIR      (make tables, section 'random')
"""
import datetime
import os
import platform

from benchrun import RESULTS, bench_section


def main():
    data, commit = bench_section("random_access.py", "random", "BM_Codec_Page(Cost|HeightSweep)/|BM_Predictive(Tiled|Sliced)Study/", "random_access")
    cost, sweep, tiled, sliced = {}, {}, [], []
    for b in data["benchmarks"]:
        if b.get("error_occurred"):
            continue
        parts = b["name"].split("/")
        if parts[0] == "BM_PredictiveSlicedStudy":
            sliced.append((["lossless", "0.01σ", "0.1σ"][int(parts[1])], b))
            continue
        if parts[0] == "BM_PredictiveTiledStudy":
            tiled.append((b["label"], ["lossless", "0.01σ", "0.1σ"][int(parts[2])], 1 << int(parts[3]), b))
            continue
        key = (parts[1], parts[2])
        (cost if parts[0] == "BM_Codec_PageCost" else sweep)[key] = b
    label = {"e0.00": "lossless", "e0.01": "0.01σ"}
    L = ["# Random access (issue 4 budget: a 1/8 region decode reads <= 30 % of the file; page "
         "independence and node records cost <= 15 %)", "",
         "Default options (`balanced`, mean model), lossless and L∞ 0.01σ. `read`: bytes a decode of "
         "the region [0, n/2) in every axis reads (header, top records, page index and every page it "
         "touches), over the file. `alone`: that region coded as a volume of its own with the same "
         "options, over the file: an estimate of the least any layout must read for it. `zstd alone`: "
         "the same with zstd -19 (region over whole volume). `independence`: the file over the same "
         "encode as one page, minus 1; `of the file`: the bytes that costs over the file (the issue's "
         "measure, 1 - one page / file). `records`: node records' share of the file. `corners mean` / "
         "`worst corner`: the same read for each of the eight 1/8 regions of the volume halved on "
         "every axis ([0, n/2) or [n/2, n) per axis), their mean and largest. `8 alone`: the eight "
         "orthants each coded as a volume of its own, their pages' bytes summed over the one-page "
         "file's, minus 1 (each one page, at the whole volume's absolute bound): an estimate of what "
         "independence costs when each 1/8 region is pages of its own, whatever the layout, since a "
         "region coded alone loses the matches, symmetry and context it shares with the rest (an "
         "estimate from above: pages inside one file share its header, lattice and upper tree, and "
         "may cost less, as ironProt's do); `worst alone`: the largest orthant's pages over the file, "
         "about the least a decode of that region reads. `alone` is coded the same way.", "",
         "Run: `bench/tables/random_access.py build` at commit %s on %s, %s." % (
             commit, platform.node() or "?", datetime.date.today().isoformat()), "",
         "| volume | bound | pages | read | corners mean | worst corner | alone | zstd alone | independence | of the file | records | 8 alone | worst alone |",
         "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for (v, e), b in cost.items():
        L.append("| %s | %s | %d | %.1f %% | %.1f %% | %.1f %% | %.1f %% | %.1f %% | %+.1f %% | %+.1f %% | %.1f %% | %+.1f %% | %.1f %% |" % (
            v, label.get(e, e), b["pages"], 100 * b["read_frac_1_8"], 100 * b["read_frac_corner_mean"],
            100 * b["read_frac_corner_max"], 100 * b["region_alone_frac"],
            100 * b["region_alone_zstd19_frac"], 100 * b["independence_cost"],
            100 * (1 - 1 / (1 + b["independence_cost"])), 100 * b["record_share"],
            100 * b["octants_alone_cost"], 100 * b["worst_octant_alone_frac"]))
    L += ["", "## Every page height", "",
          "Pages are BON subtrees of height P (edge 2^P samples); the default is marked *. Each cell: "
          "file size over the one-page file (and the independence cost that is, over the file) / share of "
          "the file the 1/8 region decode reads.", "",
          "| volume | bound | P | size / one page | of the file | read |", "|---|---|--:|--:|--:|--:|"]
    for (v, e), b in sweep.items():
        ps = sorted({int(k[1:].split("_")[0]) for k in b if k.startswith("P") and k.endswith("_read_frac_1_8")})
        for P in ps:
            mark = "*" if P == int(b["default_P"]) else ""
            ratio = b["P%d_size_over_one_page" % P]
            L.append("| %s | %s | %d%s | %.3f | %.1f %% | %.1f %% |" % (
                v, label.get(e, e), P, mark, ratio, 100 * (1 - 1 / ratio), 100 * b["P%d_read_frac_1_8" % P]))
    L += ["", "## Design study: sub-page tiles with shared coarse levels", "",
          "What the 64³-class volumes would cost if a page coded its coarse samples (every coordinate a "
          "multiple of E) once and the rest per tile of edge E, each tile's edges, low faces and interior "
          "predicted with every coarser stratum known, so that a region decode needs only its tiles and "
          "the boundaries of the next tile up (`BM_PredictiveTiledStudy`, bench/bench_predictive.cpp: the "
          "whole volume as one predictive block against the tiled payloads, fixed payload headers taken "
          "off and 7 bytes charged per tile chunk, an optimistic estimate). `tiled / one block`: file "
          "growth; `read`: share of the tiled file a decode of [0, n/2) reads. The budget needs both "
          "≤ 1.15 and ≤ 30 %.", "",
          "| volume | bound | E | one block (bytes) | tiled / one block | read |", "|---|---|--:|--:|--:|--:|"]
    for v, bound, E, b in sorted(tiled, key=lambda r: (r[0], r[2])):
        L.append("| %s | %s | %d | %d | %.2f | %.1f %% |" % (
            v, bound, E, b["one_block"], b["tiled_over_one_block"], 100 * b["read_frac_1_8"]))
    L += ["", "## Design study: 4-D pages coded per time step", "",
          "One time step of a 4-D series reads every page that spans it: all 32 steps at the default "
          "height ([slice_reads.md](slice_reads.md)). What if a 32⁴ page coded its samples with even "
          "spatial coordinates (every step) as one payload, then each time step's other samples, which "
          "the finest level predicts within the step, as a 3-D payload of its own with those known "
          "(`BM_PredictiveSlicedStudy`, bench/bench_predictive.cpp; `mdtcodec synth blobs4d` "
          "64³×32 f32, whole payloads with their headers, the naive layout)? `sliced / one payload`: "
          "growth of the pages' payloads; `classic / one payload`: the same pages coded whole in the "
          "classic order only, whose finest level, like the slices', predicts along one axis at a time "
          "(the multi-axis order also predicts along time there); `coarse`: the shared payload's share "
          "of the sliced pages; `read`: share one time step would read (the shared payload and its own).", "",
          "| series | bound | one payload (bytes) | sliced / one payload | classic / one payload | coarse | read |",
          "|---|---|--:|--:|--:|--:|--:|"]
    for bound, b in sliced:
        L.append("| %s | %s | %d | %.2f | %.2f | %.1f %% | %.1f %% |" % (
            b["label"], bound, b["one_payload"], b["sliced_over_one_payload"], b["classic_over_one_payload"],
            100 * b["coarse_share"],
            100 * b["read_frac_one_step"]))
    with open(os.path.join(RESULTS, "random_access.md"), "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
