#!/usr/bin/env python3
"""`make tables` sections. Usage: tables.py SECTION  (run by bench/make_tables.sh, which sets
MDT_BUILD, MDT_DATA, MDT_WORK, MDT_RESULTS). Sections:

  prepare  generated volumes (Mandelbrot 256^3, Marschner-Lobb 64^3), the volume list
  table2   the paper's Table 2: space ratios, paper accounting and file bytes, + importance/region
  table3   the paper's Table 3: build time, render time per image error level, speedups
  rd       rate-distortion: mdt models x codecs vs gzip -9, zstd -19, zfp; headline table
  speed    encode/decode MB/s of mdt, zfp, zstd, gzip (median of MDT_REPS runs)
  fourd    one 4-D tree vs one 3-D tree per time step
  fig5     the Figure 5 error-exponent experiment (q = 2, 6, 12 at equal node count)

Only the public tools are used: mdtcodec, mdtrender, zfp, zstd, gzip.
"""
import glob
import math
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import (ctx, die, run, run_json, timed, median, volume_info, load_volumes,  # noqa
                    vol_by_name, selected, raw_of, float32_copy, write_csv, md_table, f3, g3,
                    save_json, read_json, pmap, rel)

MODELS = ["mean", "voxel-linear", "cell-linear"]
CODECS = ["plain", "predictive"]
T2_ERRORS = [0.0, 0.01, 0.05]          # the paper's L2 bounds, relative to sigma
BIG = 4_000_000                        # samples above which a volume counts as "large"

# Table 3: the large volumes that are swept (voxel mean only); bisection steps per level.
T3_LARGE = ["embryo", "frogtissue_crop", "mandelbrot256"]
SWEEP_STEPS = int(os.environ.get("MDT_SWEEP_STEPS", "4"))

# Volumes of the rate-distortion study; the large one gets a reduced grid.
RD_VOLUMES = ["neghip", "hydrogen", "headsq_quarter", "marschner-lobb64", "mandelbrot256"]
RD_ERRORS = [0.0, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3]   # L-inf bounds, relative to sigma
RD_ERRORS_BIG = [0.0, 0.01, 0.1]
ZFP_RATES = [2, 4, 8]
HEADLINE_BOUNDS = [0.0, 0.01, 0.1]

# Importance / region rows (as the paper's Dolphin rows) on the CT head: air below ~300 gets
# importance 0.05, tissue above 600 gets 1; the region keeps the centre of the head.
IMP_VOLUME = "headsq_quarter"
IMP_TF = "# value importance (piecewise linear)\n0 0.05\n300 0.05\n600 1\n4000 1\n"
IMP_REGION = "8:56,8:56,16:80"

# Figure 5
FIG5_VOLUME = "neghip"
FIG5_QS = [2, 6, 12]
FIG5_LEVEL = 4
FIG5_TOL = 0.03


def W(*p):
    return os.path.join(ctx().work, *p)


def R(*p):
    return os.path.join(ctx().results, *p)


def short_model(m):
    return {"mean": "voxel mean", "voxel-linear": "voxel trilinear",
            "cell-linear": "cell trilinear"}[m]


# ====================================================================== prepare
def prepare():
    c = ctx()
    os.makedirs(W("gen"), exist_ok=True)
    gen = [("mandelbrot256", "mandelbrot", "256"), ("marschner-lobb64", "marschner-lobb", "64")]
    for name, kind, size in gen:
        run("prepare", [c.mdtcodec, "synth", kind, W("gen", name + ".nhdr"),
                        "--size", size, "--type", "f32", "-q"])
    paths = sorted(glob.glob(os.path.join(c.data, "*.nhdr")))
    if not paths:
        die("no .nhdr volumes in " + c.data)
    vols = []
    for p in paths + [W("gen", g[0] + ".nhdr") for g in gen]:
        j = volume_info(p, "prepare")
        name = os.path.splitext(os.path.basename(p))[0]
        vols.append({"name": name, "path": p, "dims": j["dims"], "type": j["type"],
                     "samples": j["samples"], "bytes": j["bytes"], "sigma": j["sigma"],
                     "min": j["min"], "max": j["max"],
                     "source": "generated" if p.startswith(c.work) else "shared"})
    save_json("volumes.json", vols)
    rows = [[v["name"], "×".join(map(str, v["dims"])), v["type"], v["samples"],
             "%.6g" % v["sigma"], v["source"]] for v in vols]
    with open(R("volumes.md"), "w") as f:
        f.write("# Volumes\n\nMeasured with `mdtcodec info --json` (σ = population standard "
                "deviation).\n\n")
        f.write(md_table(["volume", "dims", "type", "samples", "σ", "source"], rows,
                         ["---", "---", "---", "--:", "--:", "---"]))
    write_csv(R("volumes.csv"), ["volume", "dims", "type", "samples", "sigma", "source"],
              [[v["name"], "x".join(map(str, v["dims"])), v["type"], v["samples"], v["sigma"],
                v["source"]] for v in vols])


# ====================================================================== table 2
def _compress_json(section, v, out, args):
    c = ctx()
    return run_json(section, [c.mdtcodec, "compress", v["path"], out, "--json", "-q"] + args)


def _importance_rows(v):
    """Importance/region rows: the report's accounting, reproduced with `compress`."""
    tf = R("headsq_importance.tf")
    with open(tf, "w") as f:
        f.write(IMP_TF)
    os.makedirs(W("t2"), exist_ok=True)
    rank = len(v["dims"])
    jobs = []
    for m in MODELS:
        for e in T2_ERRORS:
            jobs.append((m, e, "importance+region",
                         ["--importance", tf, "--region", IMP_REGION]))
    # One check row with neither, to confirm the reproduction equals `mdtcodec report`.
    jobs.append(("mean", 0.01, "check", []))

    def one(job):
        m, e, kind, extra = job
        base = ["--model", m, "--error", repr(e), "--norm", "2"] + extra
        tag = "%s-%s-%s-e%g" % (v["name"], kind, m, e)
        P = _compress_json("table2", v, W("t2", tag + "-paper.mdt"),
                           base + ["--record-height", "1"])
        coeff = 1 if m == "mean" else 2 ** rank
        node_bytes = 12 + 4 * coeff
        frac = (P["retained_samples"] * 4 + P["nodes"] * node_bytes) / (v["samples"] * 4.0)
        files = {}
        for cd in CODECS:
            F = _compress_json("table2", v, W("t2", tag + "-" + cd + ".mdt"),
                               base + ["--codec", cd])
            files[cd] = F
        return {"model": m, "error": e, "kind": kind, "paper_nodes": P["nodes"],
                "paper_retained_samples": P["retained_samples"], "node_bytes": node_bytes,
                "paper_fraction": frac,
                "file_fraction": {cd: files[cd]["output_bytes"] / files[cd]["input_bytes"]
                                  for cd in CODECS},
                "file_bytes": {cd: files[cd]["output_bytes"] for cd in CODECS}}
    return pmap(one, jobs)


def table2():
    c = ctx()
    vols = load_volumes()

    def rep(v):
        return v["name"], run_json("table2", [c.mdtcodec, "report", v["path"], "--json", "-q"])
    reports = dict(pmap(rep, vols))
    imp = _importance_rows(vol_by_name(IMP_VOLUME))
    if IMP_VOLUME not in reports:
        reports[IMP_VOLUME] = rep(vol_by_name(IMP_VOLUME))[1]
    save_json("table2.json", {"reports": reports, "importance": imp})

    # consistency check of the reproduced accounting against report
    chk = [r for r in imp if r["kind"] == "check"][0]
    ref = [r for r in reports[IMP_VOLUME]["rows"]
           if r["model"] == "mean" and abs(r["error"] - 0.01) < 1e-12 and r["codec"] == "plain"][0]
    check_ok = (chk["paper_nodes"] == ref["paper_nodes"] and
                abs(chk["paper_fraction"] - ref["paper_fraction"]) < 1e-9)
    if not check_ok:
        print("make_tables: WARNING: compress-based accounting (%d nodes, %.6f) differs from "
              "report (%d nodes, %.6f)" % (chk["paper_nodes"], chk["paper_fraction"],
                                          ref["paper_nodes"], ref["paper_fraction"]),
              file=sys.stderr)

    csv_rows, md_rows = [], []
    for v in vols:
        rep_ = reports[v["name"]]
        for m in MODELS:
            cells_p, cells_f = [], []
            for e in T2_ERRORS:
                rows = [r for r in rep_["rows"] if r["model"] == m and abs(r["error"] - e) < 1e-12]
                byc = {r["codec"]: r for r in rows}
                p = rows[0]
                cells_p.append(f3(p["paper_fraction"]))
                cells_f.append("%s / %s" % (f3(byc["plain"]["file_fraction"]),
                                            f3(byc["predictive"]["file_fraction"])))
                for r in rows:
                    csv_rows.append([v["name"], "x".join(map(str, v["dims"])), v["type"], m, e,
                                     r["codec"], "none", r["paper_nodes"],
                                     r["paper_retained_samples"], r["node_bytes"],
                                     r["paper_fraction"], r["file_bytes"], r["input_bytes"],
                                     r["file_fraction"], r["rmse_sigma"],
                                     r["max_abs_error_sigma"]])
            md_rows.append([v["name"], short_model(m)] + cells_p + cells_f)
    imp_md = []
    for m in MODELS:
        cells_p, cells_f = [], []
        for e in T2_ERRORS:
            r = [x for x in imp if x["kind"] != "check" and x["model"] == m
                 and abs(x["error"] - e) < 1e-12][0]
            cells_p.append(f3(r["paper_fraction"]))
            cells_f.append("%s / %s" % (f3(r["file_fraction"]["plain"]),
                                        f3(r["file_fraction"]["predictive"])))
            for cd in CODECS:
                csv_rows.append([IMP_VOLUME, "", "", m, e, cd, "importance+region " + IMP_REGION,
                                 r["paper_nodes"], r["paper_retained_samples"], r["node_bytes"],
                                 r["paper_fraction"], r["file_bytes"][cd], "",
                                 r["file_fraction"][cd], "", ""])
        imp_md.append([IMP_VOLUME + " + importance/restrict", short_model(m)] + cells_p + cells_f)
    write_csv(R("table2.csv"),
              ["volume", "dims", "type", "model", "error_l2_sigma", "codec", "importance_region",
               "paper_nodes", "paper_retained_samples", "node_bytes", "paper_fraction",
               "file_bytes", "input_bytes", "file_fraction", "rmse_sigma", "max_abs_sigma"],
              csv_rows)
    hdr = ["volume", "model", "paper: no error", "paper: 1 %", "paper: 5 %",
           "file plain / pred: no error", "1 %", "5 %"]
    al = ["---", "---", "--:", "--:", "--:", "--:", "--:", "--:"]
    with open(R("table2.md"), "w") as f:
        f.write("# Table 2 reproduced: space usage\n\n")
        f.write("Ratio of the space of the representation to the original data, per volume, "
                "model and L2 error bound (0, 1 %, 5 % of σ), made by `mdtcodec report --json`.\n\n"
                "- **paper**: the paper's accounting — every data value 4 bytes, every node a "
                "record of 12 + 4·coefficients bytes (16 for the mean, 44 for the trilinear "
                "models in 3-D), divided by samples × 4 bytes.\n"
                "- **file**: real `.mdt` bytes (default layout) divided by the native sample "
                "bytes (u8 volumes: 1 byte a sample), with the plain / predictive sample codec.\n\n")
        f.write(md_table(hdr, md_rows, al))
        f.write("\n## + Importance/Restrict (as the paper's Dolphin rows)\n\n"
                "`%s` (a CT head, short data like the Dolphin) compressed with "
                "`--importance headsq_importance.tf --region %s` (file in this directory: air "
                "below 300 has importance 0.05, tissue above 600 importance 1; the region is "
                "the centre of the head). `report` has no importance/region options, so these "
                "rows use `mdtcodec compress --json` twice per cell: with `--record-height 1` "
                "for the paper accounting (same formula as `report`) and with the default "
                "layout per codec for the file bytes. Check: the same procedure without "
                "importance/region on mean / 1 %% gives %d nodes, paper ratio %s; `report` "
                "gives %d nodes, %s — %s.\n\n"
                % (IMP_VOLUME, IMP_REGION, chk["paper_nodes"], f3(chk["paper_fraction"]),
                   ref["paper_nodes"], f3(ref["paper_fraction"]),
                   "identical" if check_ok else "**they differ**"))
        f.write(md_table(hdr, imp_md, al))
        f.write("\nPaper, for reference (Table 2, Hipip 64³ float, the same protein as neghip): "
                "voxel mean 1.57 / 1.03 / 0.55, voxel trilinear 1.57 / 0.59 / 0.27, "
                "cell trilinear 2.57 / 1.21 / 0.42; Dolphin + importance/restrict voxel mean "
                "0.21 / 0.17 / 0.08.\n")


# ====================================================================== table 3
T3_LAYOUT_VOLUMES = ["headsq_quarter", "neghip"]
T3_LAYOUTS = [("default (H = 4, automatic P)", []),
              ("H = 2, P = 4", ["--record-height", "2", "--page-height", "4"]),
              ("H = 2, P = 3", ["--record-height", "2", "--page-height", "3"])]


def _table3_layouts(c):
    """The share of the file a level-4 frame reads against the file layout: node records down
    to height H and pages of height P (cell trilinear, lossless, L2 nodal error)."""
    rows = []
    for name in T3_LAYOUT_VOLUMES:
        v = next((x for x in load_volumes() if x["name"] == name), None)
        if v is None:
            continue
        for label, args in T3_LAYOUTS:
            mdt = W("t3", "%s-layout-%s.mdt" % (name, "-".join(args[1::2]) or "default"))
            cj = _compress_json("table3", v, mdt, ["--model", "cell-linear", "--error", "0",
                                                   "--norm", "2"] + args)
            sw = run_json("table3", [c.mdtrender, "sweep", mdt, "--size", c.sweep_size,
                                     "--frames", str(c.reps), "--steps", str(SWEEP_STEPS),
                                     "--json", "-q"])
            lv = {l["level"]: l for l in sw["levels"]}
            rows.append([name, label, cj["output_bytes"],
                         "%.1f×" % lv[2]["speedup"], "%.1f×" % lv[4]["speedup"],
                         "%.0f %%" % (100.0 * lv[4]["bytes_read"] / cj["output_bytes"])])
    if not rows:
        return
    with open(R("table3.md"), "a") as f:
        f.write("\n## File layout and the share read at level 4\n\n"
                "A level-4 cut of these small volumes goes below the record height H into "
                "nearly every page, and a page (height P) is read whole. Records further down "
                "and smaller pages let the frame read less, for a larger file (cell trilinear, "
                "lossless, `mdtcodec compress --record-height H --page-height P`, then the "
                "same sweep):\n\n")
        f.write(md_table(["volume", "layout", "file bytes", "level 2", "level 4",
                          "file read at L4"], rows, ["---", "---", "--:", "--:", "--:", "--:"]))


def table3():
    c = ctx()
    allv = [v for v in load_volumes() if len(v["dims"]) == 3]
    vols = [v for v in allv if v["samples"] <= BIG or v["name"] in T3_LARGE]
    skipped = [v["name"] for v in allv if v not in vols]
    os.makedirs(W("t3"), exist_ok=True)
    out = []
    def shared(v):
        return os.path.abspath(v["path"]).startswith(os.path.abspath(c.data) + os.sep)
    # Every model on every shared volume (issue 5); large generated ones, mean only.
    mean_only = [v["name"] for v in vols if v["samples"] > BIG and not shared(v)]
    for v in vols:
        models = ["mean"] if v["name"] in mean_only else MODELS
        for m in models:
            secs = []
            for _ in range(c.reps):
                j = run_json("table3", [c.mdtcodec, "tree", v["path"], "--model", m, "--norm",
                                        "2", "--json", "-q"])
                secs.append(j["seconds"])
            mdt = W("t3", "%s-%s.mdt" % (v["name"], m))
            cj = _compress_json("table3", v, mdt, ["--model", m, "--error", "0", "--norm", "2"])
            sw = run_json("table3", [c.mdtrender, "sweep", mdt, "--size", c.sweep_size,
                                     "--frames", str(c.reps), "--steps", str(SWEEP_STEPS),
                                     "--json", "-q"])
            out.append({"volume": v["name"], "model": m, "samples": v["samples"],
                        "build_s": median(secs), "build_runs": secs, "tree_nodes": j["nodes"],
                        "file_bytes": cj["output_bytes"], "sweep": sw})
            print("table3: %s %s done" % (v["name"], m), file=sys.stderr)
    renderer = "mdtrender (OSMesa)"
    if out:
        probe = W("t3", "renderer-probe.png")
        j = run_json("table3", [c.mdtrender, W("t3", "%s-%s.mdt" % (out[0]["volume"],
                                                               out[0]["model"])),
                                "-o", probe, "--size", "64", "--error", "16", "--json", "-q"])
        renderer = j.get("renderer", renderer)
        os.remove(probe)
    save_json("table3.json", out)

    def ratios(r, k):
        """Level 0 over level k: nodes drawn, fragments, and the work bound: the largest ratio
        of nodes visited, nodes drawn, triangles and fragments. A frame whose cost is a fixed
        part plus a cost per visited node, drawn node, triangle and fragment (each >= 0)
        cannot speed up by more than the largest of these ratios (the mediant inequality)."""
        lv = {l["level"]: l for l in r["sweep"]["levels"]}
        if 0 not in lv or k not in lv or "fragments" not in lv[k]:
            return None
        a_, b_ = lv[0], lv[k]
        q = lambda key: a_[key] / max(1, b_[key])
        return {"nodes": q("nodes_drawn"), "fragments": q("fragments"),
                "bound": max(q("nodes_visited"), q("nodes_drawn"), q("triangles"), q("fragments"))}

    def ratio_cell(r, key):
        x, y = ratios(r, 2), ratios(r, 4)
        return "%.1f× / %.1f×" % (x[key], y[key]) if x and y else "–"

    csv_rows, md_rows = [], []
    for r in out:
        lv = {l["level"]: l for l in r["sweep"]["levels"]}
        cells = []
        for k in range(5):
            l = lv.get(k)
            if l is None:
                cells.append("–")
                continue
            cells.append("%.1f" % l["render_ms"] if k == 0 else
                         "%.1f (%.1f×)" % (l["render_ms"], l["speedup"]))
            csv_rows.append([r["volume"], r["model"], r["build_s"], k, l["error"],
                             l.get("achieved_level"), l["render_ms"], l["speedup"], l["rme2"],
                             l["mae"], l.get("nodes_visited", 0), l["nodes_drawn"],
                             l.get("triangles", 0), l.get("fragments", 0), l["bytes_read"]])
        md_rows.append([r["volume"], short_model(r["model"]), "%.3f" % r["build_s"]] + cells +
                       [lv[0]["nodes_drawn"] if 0 in lv else "–",
                        lv[4]["nodes_drawn"] if 4 in lv else "–",
                        ratio_cell(r, "nodes"), ratio_cell(r, "fragments"),
                        ratio_cell(r, "bound"),
                        "%.0f %%" % (100.0 * lv[4]["bytes_read"] / r["file_bytes"])
                        if 4 in lv and r["file_bytes"] else "–"])
    write_csv(R("table3.csv"), ["volume", "model", "build_s", "level", "threshold_sigma",
                                "achieved_level", "render_ms", "speedup", "rme2", "mae",
                                "nodes_visited", "nodes_drawn", "triangles", "fragments",
                                "bytes_read"], csv_rows)
    with open(R("table3.md"), "w") as f:
        f.write("# Table 3 reproduced: time versus image error level\n\n"
                "Per 3-D volume and model: tree build time (`mdtcodec tree --json` `seconds`, "
                "median of %d runs), then `mdtrender sweep --size %s --frames %d --json` on the "
                "lossless (error 0, L2 nodal error) `.mdt` file: the render time (ms, median of "
                "%d frames after a warm-up) of the standard image (level 0: error 0, all the "
                "way down = the paper's 'Go Deep') and of the largest thresholds whose images "
                "stay within image error levels 1–4 (RME2 ≤ 3/6/9/12, MAE ≤ 10/20/40/80 on "
                "0–255, non-black pixels), with the speedup over level 0 measured in the same "
                "sweep (`--steps %d` geometric bisection steps after the tool's doubling "
                "scan, i.e. thresholds to within 2^(1/%d)). Every shared 3-D volume is swept "
                "with every model; of the generated volumes above %d samples only %s, with the "
                "voxel mean model only, to bound the run time (not swept: %s). "
                "The paper's 'No Tree' column has no counterpart here (the renderer always "
                "walks the tree). Renderer: %s.\n\n"
                % (c.reps, c.sweep_size, c.reps, c.reps, SWEEP_STEPS, 2 ** SWEEP_STEPS, BIG,
                   " and ".join(mean_only) or "none",
                   ", ".join(skipped) or "none",
                   renderer))
        f.write(md_table(["volume", "model", "build (s)", "level 0 (ms)", "level 1",
                          "level 2", "level 3", "level 4", "nodes L0", "nodes L4",
                          "nodes L0/L2 / L0/L4", "fragments L0/L2 / L0/L4",
                          "work bound L2 / L4", "file read at L4"],
                         md_rows, ["---", "---"] + ["--:"] * 11))
        cal = [l for r in out for l in r["sweep"]["levels"] if l.get("fragment_ns")]
        eff = [(l["render_ms"] * 1e6 / l["fragments"]) for r in out for l in r["sweep"]["levels"]
               if l["level"] == 4 and l.get("fragments")]
        f.write("\n**What limits the speedups.** `fragments` is a frame's fill (a "
                "GL_SAMPLES_PASSED query: every pixel of every drawn triangle). From level 0 "
                "to level L it falls far less than the node count, because a coarse box covers "
                "the pixels of the boxes it replaces. 'work bound' is the largest of the "
                "level-0-to-level-L ratios of nodes visited, nodes drawn, triangles and "
                "fragments. A frame that costs a fixed part plus a cost per visited node, drawn "
                "node, triangle and fragment, the same at both levels, cannot speed up by more "
                "than that ratio (the mediant inequality). Where the bound is below the target "
                "(10× at level 2, 50× at level 4), no faster drawing of the same cut meets it: "
                "the cut is what the image error allows at that level, so the limit is the "
                "data and the image error metric. Where the bound is above the target and the "
                "measured speedup is not, the coarse boxes' pixels are the cost: ")
        if cal and eff:
            f.write("the sweep's calibration frames (64 layers of one domain-sized box) cost "
                    "%.2f ns per fragment over an empty frame of %.2f ms (median over the "
                    "sweeps), while level-4 frames cost %.0f–%.0f ns per fragment in all "
                    "(render_ms / fragments): llvmpipe pays per triangle and per partially "
                    "covered tile, and coarse boxes of a level-4 cut leave few tiles fully "
                    "covered.\n" % (median([l["fragment_ns"] for l in cal]),
                                     median([l["frame_fixed_ms"] for l in cal]),
                                     min(eff), max(eff)))
        else:
            f.write("see the sweep JSON.\n")
        f.write("\nPaper, for reference (Table 3, Hipip, c.p.u. seconds on a Reality Engine II): "
                "voxel mean 8.81 s at level 0 → 1.11 s at level 2 (7.9×) and 0.17 s at level 4 "
                "(52×); cell trilinear 18.30 → 1.78 (10×) → 0.28 (65×).\n")
    # speedup plot data: one block per (volume, model)
    with open(W("t3_speedup.dat"), "w") as f:
        for r in out:
            f.write('"%s %s"\n' % (r["volume"], r["model"]))
            for l in r["sweep"]["levels"]:
                f.write("%d %.6g\n" % (l["level"], l["speedup"]))
            f.write("\n\n")
    _table3_layouts(c)
    gnuplot("speedup.gp", {"datafile": W("t3_speedup.dat"), "outfile": R("table3_speedup.png"),
                           "nblocks": len(out)})


# ====================================================================== rate-distortion
def _cmp(section, v, b, raw_dims=None):
    c = ctx()
    cmd = [c.mdtcodec, "compare", v["path"], b, "--json", "-q"]
    if raw_dims:
        cmd += ["--dims", ",".join(map(str, v["dims"])), "--type", "f32"]
    return run_json(section, cmd)


def rd():
    c = ctx()
    os.makedirs(W("rd"), exist_ok=True)
    # Every 3-D volume gets the headline bounds; the plotted ones (RD_VOLUMES) the full grid.
    plotted = [vol_by_name(n) for n in RD_VOLUMES if selected(n)]
    vols = plotted + [v for v in load_volumes() if len(v["dims"]) == 3 and v["name"] not in RD_VOLUMES
                      and selected(v["name"])]
    jobs = []
    for v in vols:
        errs = RD_ERRORS if v["samples"] <= BIG and v["name"] in RD_VOLUMES else RD_ERRORS_BIG
        big = v["samples"] > BIG
        if v["name"] in RD_VOLUMES:  # the plotted grid: every model x forced codec
            for m in MODELS:
                for cd in CODECS:
                    for e in errs:
                        jobs.append(("mdt", v, (m, cd, e)))
        # The default per-page codec choice (auto: any codec per page, LZMA2 on exact pages)
        # at the headline bounds; on large volumes with the mean model only, to bound the time.
        for m in (["mean"] if big else MODELS):
            for e in HEADLINE_BOUNDS:
                jobs.append(("mdt", v, (m, "auto", e)))
        for e in errs:
            jobs.append(("zfp", v, ("R",) if e == 0 else ("a", e)))
        for r in ZFP_RATES:
            jobs.append(("zfp", v, ("r", r)))
        jobs.append(("gzip", v, ()))
        jobs.append(("zstd", v, ()))
    # float32 copies for zfp first (shared by the zfp jobs)
    f32 = {v["name"]: float32_copy(v, W("rd", v["name"] + ".f32")) for v in vols}

    def one(job):
        kind, v, p = job
        n = v["samples"]
        base = W("rd", v["name"])
        if kind == "mdt":
            m, cd, e = p
            out = "%s-%s-%s-e%g.mdt" % (base, m, cd, e)
            j = _compress_json("rd", v, out, ["--model", m, "--codec", cd, "--norm", "inf",
                                              "--error", repr(e)])
            cm = _cmp("rd", v, out)
            size = j["output_bytes"]
            label, param = "mdt %s %s" % (m, cd), e
        elif kind == "zfp":
            dims = [str(d) for d in v["dims"]]
            if p[0] == "R":
                mode, label, param = ["-R"], "zfp -R (lossless)", 0.0
            elif p[0] == "a":
                tol = p[1] * v["sigma"]
                mode, label, param = ["-a", repr(tol)], "zfp -a (accuracy)", p[1]
            else:
                mode, label, param = ["-r", str(p[1])], "zfp -r (rate)", p[1]
            zf = "%s-zfp%s%g.zfp" % (base, p[0], p[1] if len(p) > 1 else 0)
            dec = zf + ".raw"
            run("rd", ["zfp", "-q", "-f", "-3"] + dims + mode + ["-i", f32[v["name"]], "-z", zf])
            run("rd", ["zfp", "-q", "-f", "-3"] + dims + mode + ["-z", zf, "-o", dec])
            cm = _cmp("rd", v, dec, raw_dims=True)
            size = os.path.getsize(zf)
            os.remove(dec)
        else:
            ext = {"gzip": ".gz", "zstd": ".zst"}[kind]
            outp = base + ext
            if kind == "gzip":
                run("rd", ["gzip", "-9", "-c", raw_of(v)], stdout_path=outp)
                label = "gzip -9"
            else:
                run("rd", ["zstd", "-19", "-T1", "-q", "-c", raw_of(v)], stdout_path=outp)
                label = "zstd -19"
            size = os.path.getsize(outp)
            cm = {"rmse_sigma": 0.0, "max_abs_error_sigma": 0.0, "psnr": None, "identical": True}
            param = 0.0
        return {"volume": v["name"], "tool": kind, "label": label, "param": param,
                "bytes": size, "native_bytes": v["bytes"], "bits_per_sample": size * 8.0 / n,
                "ratio": v["bytes"] / size, "rmse_sigma": cm["rmse_sigma"],
                "max_abs_sigma": cm["max_abs_error_sigma"],
                "psnr": cm["psnr"] if cm["psnr"] is not None else math.inf,
                "lossless": bool(cm.get("identical"))}
    res = pmap(one, jobs)
    save_json("rd.json", res)
    write_csv(R("rd.csv"), ["volume", "tool", "series", "param", "bytes", "native_bytes",
                            "bits_per_sample", "ratio", "rmse_sigma", "max_abs_sigma", "psnr_db",
                            "lossless"],
              [[r["volume"], r["tool"], r["label"], r["param"], r["bytes"], r["native_bytes"],
                r["bits_per_sample"], r["ratio"], r["rmse_sigma"], r["max_abs_sigma"],
                "inf" if math.isinf(r["psnr"]) else r["psnr"], int(r["lossless"])] for r in res])
    with open(R("rd.md"), "w") as f:
        f.write("# Rate–distortion\n\nBits per sample (compressed bytes × 8 / samples) against "
                "PSNR (peak = max − min of the original) and maximum absolute error in units "
                "of σ, all measured in one run by `mdtcodec compare` against the original. "
                "mdt: `mdtcodec compress --norm inf --error E` (an L∞ bound of E·σ) per model "
                "and sample codec (`--codec plain|predictive` on the plotted volumes; the default "
                "`--codec auto` at the headline bounds on every volume, mean model only on "
                "volumes above %d samples). zfp 1.0 CLI on a float32 copy "
                "of the samples: `-R` (lossless), `-a E·σ` at the same absolute tolerances, "
                "`-r 2/4/8`; decoded with `-z … -o …` and compared as raw f32. gzip -9 and "
                "zstd -19 (-T1) on the native sample bytes (lossless). Ratio = native sample "
                "bytes / compressed bytes. Plots: `rd_psnr_<volume>.png`, "
                "`rd_maxerr_<volume>.png`.\n" % BIG)
        for v in vols:
            rows = [r for r in res if r["volume"] == v["name"]]
            f.write("\n## %s (%s %s, σ = %.6g)\n\n" % (v["name"], "×".join(map(str, v["dims"])),
                                                       v["type"], v["sigma"]))
            f.write(md_table(["series", "param", "bits/sample", "ratio", "PSNR (dB)",
                              "max abs (σ)", "rmse (σ)"],
                             [[r["label"], g3(r["param"]), "%.3f" % r["bits_per_sample"],
                               "%.2f" % r["ratio"], "∞" if math.isinf(r["psnr"]) else
                               "%.2f" % r["psnr"], g3(r["max_abs_sigma"]), g3(r["rmse_sigma"])]
                              for r in rows],
                             ["---", "--:", "--:", "--:", "--:", "--:", "--:"]))
    # plot data
    for v in plotted:
        rows = [r for r in res if r["volume"] == v["name"]]
        series = []
        for r in rows:
            if r["label"] not in series:
                series.append(r["label"])
        lossy = [r for r in rows if not r["lossless"]]
        ps = [r["psnr"] for r in lossy if not math.isinf(r["psnr"])] or [0, 100]
        es = [r["max_abs_sigma"] for r in lossy if r["max_abs_sigma"] > 0] or [1e-3, 1]
        for kind, key, lo, hi in (("psnr", "psnr", min(ps) - 5, max(ps) + 10),
                                  ("maxerr", "max_abs_sigma", min(es) / 2, max(es) * 2)):
            dat = W("rd_%s_%s.dat" % (kind, v["name"]))
            lld = W("rd_%s_%s_lossless.dat" % (kind, v["name"]))
            nb = nll = 0
            with open(dat, "w") as f:
                for s in series:
                    fin = sorted([r for r in rows if r["label"] == s and not r["lossless"]],
                                 key=lambda r: r["bits_per_sample"])
                    if not fin:
                        continue
                    f.write('"%s"\n' % s)
                    for r in fin:
                        f.write("%.6g %.6g\n" % (r["bits_per_sample"], r[key]))
                    f.write("\n\n")
                    nb += 1
            # lossless points (no finite error to plot) as vertical lines: the smallest
            # lossless mdt file (error 0), zfp -R, zstd -19, gzip -9
            ll = [r for r in rows if r["lossless"] and r["tool"] != "mdt"]
            m0 = [r for r in rows if r["tool"] == "mdt" and r["param"] == 0]
            if m0:
                ll.append(min(m0, key=lambda r: r["bytes"]))
            with open(lld, "w") as f:
                for r in sorted(ll, key=lambda r: r["bits_per_sample"]):
                    f.write('"%s, lossless"\n%.6g %.6g\n%.6g %.6g\n\n\n'
                            % (r["label"].replace(" (lossless)", ""), r["bits_per_sample"], lo,
                               r["bits_per_sample"], hi))
                    nll += 1
            gnuplot("rd.gp", {"datafile": dat, "llfile": lld,
                              "outfile": R("rd_%s_%s.png" % (kind, v["name"])),
                              "nblocks": nb, "nll": nll, "vol": v["name"], "kind": kind,
                              "ylo": lo, "yhi": hi})
    headline(res, vols)


# SZ3 3.3.2 ratios at L-inf 0.01 sigma / 0.1 sigma on the shared volumes, as quoted in issue 4
# (measured by the author; SZ3 is not a Debian package, so not rerun here).
SZ3_QUOTED = {"ironProt": (4.17, 14.6), "neghip": (4.05, 15.7), "bolt": (10.3, 25.0),
              "embryo": (4.86, 9.90), "headsq_quarter": (5.30, 14.9),
              "HeadMRVolume": (1.53, 3.74), "hydrogen": (72.2, 155.0),
              "frogtissue_crop": (20.4, 21.6)}


def headline(res, vols):
    rows = []
    csv_rows = []
    for v in vols:
        rs = [r for r in res if r["volume"] == v["name"]]
        zstd = [r for r in rs if r["tool"] == "zstd"][0]
        gz = [r for r in rs if r["tool"] == "gzip"][0]
        for b in HEADLINE_BOUNDS:
            m = [r for r in rs if r["tool"] == "mdt" and abs(r["param"] - b) < 1e-12]
            if not m:
                continue
            best = min(m, key=lambda r: r["bytes"])
            if b == 0:
                z = [r for r in rs if r["tool"] == "zfp" and r["label"].startswith("zfp -R")][0]
            else:
                z = [r for r in rs if r["tool"] == "zfp" and r["label"].startswith("zfp -a")
                     and abs(r["param"] - b) < 1e-12][0]
            sz3 = SZ3_QUOTED.get(v["name"], (None, None))[{0.01: 0, 0.1: 1}[b]] if b else None
            rows.append([v["name"], "lossless" if b == 0 else "%gσ" % b,
                         "%.2f (%s)" % (best["ratio"], best["label"][4:]),
                         "%.2f" % zstd["ratio"], "%.2f" % gz["ratio"], "%.2f" % z["ratio"],
                         "%.2f" % sz3 if sz3 else "–",
                         "%.2f×" % (best["ratio"] / zstd["ratio"]),
                         "%.2f×" % (best["ratio"] / z["ratio"]),
                         "%.2f×" % (best["ratio"] / sz3) if sz3 else "–",
                         g3(best["max_abs_sigma"]), g3(z["max_abs_sigma"])])
            csv_rows.append([v["name"], b, best["label"], best["ratio"], zstd["ratio"],
                             gz["ratio"], z["ratio"], best["max_abs_sigma"], z["max_abs_sigma"]])
    write_csv(R("headline.csv"), ["volume", "bound_linf_sigma", "mdt_best", "mdt_ratio",
                                  "zstd19_ratio", "gzip9_ratio", "zfp_ratio", "mdt_max_abs_sigma",
                                  "zfp_max_abs_sigma"], csv_rows)
    with open(R("headline.md"), "w") as f:
        f.write("# Headline: mdt vs zstd -19 vs zfp\n\n"
                "Compression ratio (native sample bytes / compressed bytes), measured in one "
                "`make tables` run (see README.md for machine and commit). mdt: the smallest "
                "file over the three models and the plain/predictive sample codecs at an L∞ "
                "bound of 0 / 0.01σ / 0.1σ (`mdtcodec compress --norm inf --error E`; the "
                "winning model and codec in brackets). zstd -19 and gzip -9 are lossless, so "
                "their ratio is the same at every bound. zfp: `-R` for lossless, `-a E·σ` "
                "(fixed accuracy at the same absolute tolerance) otherwise, on a float32 copy. "
                "SZ3: the SZ3 3.3.2 ratios quoted in issue 4 (not rerun here: SZ3 is not "
                "packaged by Debian). The last two columns are the measured maximum errors (in "
                "σ). Full data: [rd.md](rd.md).\n\n")
        f.write(md_table(["volume", "bound", "mdt", "zstd -19", "gzip -9", "zfp", "SZ3 (quoted)",
                          "mdt / zstd", "mdt / zfp", "mdt / SZ3", "mdt max err (σ)",
                          "zfp max err (σ)"],
                         rows, ["---", "---"] + ["--:"] * 10))


# ====================================================================== speed
def speed():
    speed_one()
    speed_all()


def speed_one():
    c = ctx()
    v = vol_by_name(os.environ.get("MDT_SPEED_VOLUME", "mandelbrot256"))
    os.makedirs(W("speed"), exist_ok=True)
    S = lambda *p: W("speed", *p)  # noqa: E731
    n_mb = v["bytes"] / 1e6
    dims = [str(d) for d in v["dims"]]
    raw = raw_of(v)
    tol = 0.01 * v["sigma"]
    cases = [
        ("mdt mean lossless (auto codec)",
         [c.mdtcodec, "compress", v["path"], S("ll.mdt"), "-q", "--model", "mean", "--error", "0"],
         None, None,
         [c.mdtcodec, "decompress", S("ll.mdt"), S("ll.raw"), "-q"], None, None, S("ll.mdt")),
        ("mdt mean L∞ 0.01σ (auto codec)",
         [c.mdtcodec, "compress", v["path"], S("e.mdt"), "-q", "--model", "mean",
          "--norm", "inf", "--error", "0.01"], None, None,
         [c.mdtcodec, "decompress", S("e.mdt"), S("e.raw"), "-q"], None, None, S("e.mdt")),
        ("mdt cell-linear L∞ 0.01σ (auto codec)",
         [c.mdtcodec, "compress", v["path"], S("ce.mdt"), "-q", "--model", "cell-linear",
          "--norm", "inf", "--error", "0.01"], None, None,
         [c.mdtcodec, "decompress", S("ce.mdt"), S("ce.raw"), "-q"], None, None, S("ce.mdt")),
        ("zfp -R (lossless)",
         ["zfp", "-q", "-f", "-3"] + dims + ["-R", "-i", raw, "-z", S("r.zfp")], None, None,
         ["zfp", "-q", "-f", "-3"] + dims + ["-R", "-z", S("r.zfp"), "-o", S("r.raw")],
         None, None, S("r.zfp")),
        ("zfp -a 0.01σ",
         ["zfp", "-q", "-f", "-3"] + dims + ["-a", repr(tol), "-i", raw, "-z", S("a.zfp")],
         None, None,
         ["zfp", "-q", "-f", "-3"] + dims + ["-a", repr(tol), "-z", S("a.zfp"), "-o", S("a.raw")],
         None, None, S("a.zfp")),
        ("zstd -19 -T1", ["zstd", "-19", "-T1", "-q", "-c", raw], S("v.zst"), None,
         ["zstd", "-d", "-q", "-c", S("v.zst")], S("zst.raw"), None, S("v.zst")),
        ("gzip -9", ["gzip", "-9", "-c", raw], S("v.gz"), None,
         ["gzip", "-d", "-c", S("v.gz")], S("gz.raw"), None, S("v.gz")),
    ]
    out = []
    for name, enc, enc_out, enc_in, dec, dec_out, dec_in, comp in cases:
        te, te_all = timed("speed", enc, c.reps, stdout_path=enc_out, stdin_path=enc_in)
        td, td_all = timed("speed", dec, c.reps, stdout_path=dec_out, stdin_path=dec_in)
        size = os.path.getsize(comp)
        out.append({"codec": name, "encode_s": te, "decode_s": td, "encode_runs": te_all,
                    "decode_runs": td_all, "bytes": size, "ratio": v["bytes"] / size,
                    "encode_mbs": n_mb / te, "decode_mbs": n_mb / td})
        print("speed: %s done" % name, file=sys.stderr)
    for f_ in glob.glob(S("*.raw")):
        os.remove(f_)
    save_json("speed.json", out)
    write_csv(R("speed.csv"), ["codec", "bytes", "ratio", "encode_s_median", "decode_s_median",
                               "encode_MB_s", "decode_MB_s", "encode_runs", "decode_runs"],
              [[r["codec"], r["bytes"], r["ratio"], r["encode_s"], r["decode_s"],
                r["encode_mbs"], r["decode_mbs"], " ".join("%.4f" % t for t in r["encode_runs"]),
                " ".join("%.4f" % t for t in r["decode_runs"])] for r in out])
    zs = [r for r in out if r["codec"].startswith("zstd")][0]
    with open(R("speed.md"), "w") as f:
        f.write("# Speed: encode / decode throughput\n\n"
                "Volume: %s (%s %s, %.1f MB). Each figure is the median "
                "wall-clock time of %d runs of the whole command (process start, reading the "
                "input file, writing the output file to disk) in the same run; MB/s = "
                "native volume bytes (10⁶) / median seconds, for every tool. mdtcodec decodes "
                "to a headerless .raw. zfp reads and writes float32 raw; zstd and gzip stream "
                "through stdout. The last columns are ratios to zstd -19 within this run.\n\n"
                % (v["name"], "×".join(map(str, v["dims"])), v["type"], n_mb, c.reps))
        f.write(md_table(["codec", "ratio", "encode (MB/s)", "decode (MB/s)",
                          "encode vs zstd -19", "decode vs zstd -19"],
                         [[r["codec"], "%.2f" % r["ratio"], "%.1f" % r["encode_mbs"],
                           "%.1f" % r["decode_mbs"], "%.2f×" % (r["encode_mbs"] / zs["encode_mbs"]),
                           "%.2f×" % (r["decode_mbs"] / zs["decode_mbs"])] for r in out]))


def speed_all():
    """mdt encode/decode MB/s on every 3-D volume at the headline bounds, with zstd -19."""
    c = ctx()
    os.makedirs(W("speed"), exist_ok=True)
    S = lambda *p: W("speed", *p)  # noqa: E731
    vols = [v for v in load_volumes() if len(v["dims"]) == 3 and selected(v["name"])]
    out = []
    for v in vols:
        n_mb = v["bytes"] / 1e6
        zs = S("all-%s.zst" % v["name"])
        tze, _ = timed("speed", ["zstd", "-19", "-T1", "-q", "-c", raw_of(v)], c.reps,
                       stdout_path=zs)
        tzd, _ = timed("speed", ["zstd", "-d", "-q", "-c", zs], c.reps, stdout_path=S("all.raw"))
        zsize = os.path.getsize(zs)
        for b in HEADLINE_BOUNDS:
            f = S("all-%s-e%g.mdt" % (v["name"], b))
            te, te_all = timed("speed", [c.mdtcodec, "compress", v["path"], f, "-q", "--norm", "inf",
                                         "--error", repr(b)], c.reps)
            td, td_all = timed("speed", [c.mdtcodec, "decompress", f, S("all.raw"), "-q"], c.reps)
            size = os.path.getsize(f)
            out.append({"volume": v["name"], "bound": b, "bytes": size, "ratio": v["bytes"] / size,
                        "encode_mbs": n_mb / te, "decode_mbs": n_mb / td,
                        "zstd_ratio": v["bytes"] / zsize, "zstd_encode_mbs": n_mb / tze,
                        "zstd_decode_mbs": n_mb / tzd, "encode_runs": te_all, "decode_runs": td_all})
        print("speed: all-volumes %s done" % v["name"], file=sys.stderr)
    for f_ in glob.glob(S("*.raw")) + glob.glob(S("all-*")):
        os.remove(f_)
    save_json("speed_all.json", out)
    write_csv(R("speed_all.csv"), ["volume", "bound_linf_sigma", "bytes", "ratio", "encode_MB_s",
                                   "decode_MB_s", "zstd19_ratio", "zstd19_encode_MB_s",
                                   "zstd19_decode_MB_s"],
              [[r["volume"], r["bound"], r["bytes"], r["ratio"], r["encode_mbs"], r["decode_mbs"],
                r["zstd_ratio"], r["zstd_encode_mbs"], r["zstd_decode_mbs"]] for r in out])
    with open(R("speed_all.md"), "w") as f:
        f.write("# Speed on every volume\n\n"
                "mdt with default options (voxel mean model, automatic page codecs and page "
                "height) at the headline L∞ bounds, `mdtcodec compress --norm inf --error E` "
                "and `mdtcodec decompress` to a .raw; zstd -19 -T1 on the same native bytes. "
                "Median wall-clock time of %d runs of each whole command (process start and "
                "file I/O included), in this one run; MB/s = native bytes (10⁶) / seconds. "
                "Small volumes are dominated by process start.\n\n" % c.reps)
        f.write(md_table(["volume", "bound", "mdt ratio", "mdt encode (MB/s)",
                          "mdt decode (MB/s)", "zstd -19 ratio", "zstd encode (MB/s)",
                          "zstd decode (MB/s)"],
                         [[r["volume"], "lossless" if r["bound"] == 0 else "%gσ" % r["bound"],
                           "%.2f" % r["ratio"], "%.1f" % r["encode_mbs"], "%.1f" % r["decode_mbs"],
                           "%.2f" % r["zstd_ratio"], "%.1f" % r["zstd_encode_mbs"],
                           "%.1f" % r["zstd_decode_mbs"]] for r in out],
                         ["---", "---"] + ["--:"] * 6))


# ====================================================================== 4-D
def fourd():
    c = ctx()
    os.makedirs(W("4d"), exist_ok=True)
    size = os.environ.get("MDT_4D_SIZE", "64,64,64,16")
    vol4 = W("4d", "blobs4d.nhdr")
    run("fourd", [c.mdtcodec, "synth", "blobs4d", vol4, "--size", size, "--type", "f32", "-q"])
    i4 = volume_info(vol4, "fourd")
    T = i4["dims"][3]
    sig4 = i4["sigma"]
    # slices: exact, from a lossless 4-D file
    ll = W("4d", "blobs4d-lossless.mdt")
    run("fourd", [c.mdtcodec, "compress", vol4, ll, "-q", "--model", "mean", "--error", "0"])
    errs = T2_ERRORS

    def mk_slice(t):
        out = W("4d", "slice_t%02d.nhdr" % t)
        run("fourd", [c.mdtcodec, "decompress", ll, out, "-q", "--slice", "t=%d" % t])
        return out
    slices = pmap(mk_slice, list(range(T)))

    def rep(p):
        inf = volume_info(p, "fourd")
        # the same absolute bound as the 4-D tree: E * sigma_4D, relative to this slice's sigma
        e_rel = [repr(e * sig4 / inf["sigma"]) if inf["sigma"] > 0 else "0" for e in errs]
        j = run_json("fourd", [c.mdtcodec, "report", p, "--json", "-q", "--errors", ",".join(e_rel)])
        return {"path": p, "sigma": inf["sigma"], "samples": inf["samples"], "report": j,
                "e_rel": e_rel}
    rep4 = run_json("fourd", [c.mdtcodec, "report", vol4, "--json", "-q", "--errors",
                              ",".join(repr(e) for e in errs)])
    reps3 = pmap(rep, slices)
    res = []
    for m in MODELS:
        for i, e in enumerate(errs):
            for cd in CODECS:
                r4 = [r for r in rep4["rows"] if r["model"] == m and r["codec"] == cd
                      and abs(r["error"] - e) < 1e-12][0]
                s_nodes = s_paper = s_file = s_ret = 0
                for s in reps3:
                    er = float(s["e_rel"][i])
                    r3 = [r for r in s["report"]["rows"] if r["model"] == m and r["codec"] == cd
                          and abs(r["error"] - er) < 1e-12 * max(1.0, er)][0]
                    s_nodes += r3["paper_nodes"]
                    s_ret += r3["paper_retained_samples"]
                    s_paper += r3["paper_fraction"] * s["samples"] * 4
                    s_file += r3["file_bytes"]
                p4 = r4["paper_fraction"] * rep4["samples"] * 4
                res.append({"model": m, "error": e, "codec": cd,
                            "nodes_4d": r4["paper_nodes"], "nodes_3d": s_nodes,
                            "paper_bytes_4d": p4, "paper_bytes_3d": s_paper,
                            "paper_fraction_4d": r4["paper_fraction"],
                            "paper_fraction_3d": s_paper / (rep4["samples"] * 4),
                            "file_bytes_4d": r4["file_bytes"], "file_bytes_3d": s_file})
    save_json("fourd.json", {"dims": i4["dims"], "sigma": sig4, "rows": res})
    write_csv(R("fourd.csv"), ["model", "error_l2_sigma", "codec", "nodes_4d", "nodes_3d_sum",
                               "paper_bytes_4d", "paper_bytes_3d_sum", "paper_fraction_4d",
                               "paper_fraction_3d", "file_bytes_4d", "file_bytes_3d_sum"],
              [[r["model"], r["error"], r["codec"], r["nodes_4d"], r["nodes_3d"],
                r["paper_bytes_4d"], r["paper_bytes_3d"], r["paper_fraction_4d"],
                r["paper_fraction_3d"], r["file_bytes_4d"], r["file_bytes_3d"]] for r in res])
    md = []
    for r in res:
        if r["codec"] != "predictive":
            continue
        md.append([short_model(r["model"]), "%g %%" % (100 * r["error"]),
                   r["nodes_4d"], r["nodes_3d"], "%.3f" % (r["nodes_4d"] / r["nodes_3d"]),
                   f3(r["paper_fraction_4d"]), f3(r["paper_fraction_3d"]),
                   "%.3f" % (r["paper_bytes_4d"] / r["paper_bytes_3d"]),
                   r["file_bytes_4d"], r["file_bytes_3d"],
                   "%.3f" % (r["file_bytes_4d"] / r["file_bytes_3d"])])
    with open(R("fourd.md"), "w") as f:
        f.write("# 4-D: one 4-D tree vs one 3-D tree per time step\n\n"
                "Series: `mdtcodec synth blobs4d --size %s` (%s f32, σ = %.6g). The 3-D volumes "
                "are its %d time steps, cut exactly from a lossless 4-D file with `mdtcodec "
                "decompress --slice t=K`. Both sides run `mdtcodec report --json` at the same "
                "absolute L2 bound: E·σ₄D, passed to each slice as E·σ₄D/σ_slice. Nodes and "
                "paper space are the paper accounting (every node a record); file bytes are "
                "real `.mdt` files with the predictive codec (plain in fourd.csv). The ratio "
                "columns are 4-D / Σ 3-D (below 1: the 4-D tree is smaller). The paper reports "
                "the 4-D hierarchy about 20 %% more space efficient than multiple 3-D trees.\n\n"
                % (size, "×".join(map(str, i4["dims"])), sig4, T))
        f.write(md_table(["model", "error", "nodes 4-D", "nodes Σ3-D", "ratio",
                          "paper 4-D", "paper Σ3-D", "ratio", "file bytes 4-D",
                          "file bytes Σ3-D", "ratio"], md,
                         ["---", "--:"] + ["--:"] * 9))


# ====================================================================== figure 5
def fig5():
    c = ctx()
    os.makedirs(W("fig5"), exist_ok=True)
    v = vol_by_name(FIG5_VOLUME)
    files = {}
    for q in FIG5_QS:
        files[q] = W("fig5", "%s-q%d.mdt" % (v["name"], q))
        run("fig5", [c.mdtcodec, "compress", v["path"], files[q], "-q", "--model", "mean",
                     "--error", "0", "--norm", str(q)])
    size = c.sweep_size

    def render(q, t, png):
        return run_json("fig5", [c.mdtrender, files[q], "-o", png, "--size", size,
                                 "--error", repr(t), "--json", "-q"])
    sw = run_json("fig5", [c.mdtrender, "sweep", files[2], "--size", size, "--frames", "1",
                           "--json", "-q"])
    lv = [l for l in sw["levels"] if l["level"] == FIG5_LEVEL][0]
    t2 = lv["error"]
    std = R("fig5_standard.png")
    std_j = render(2, 0.0, std)
    tmp = W("fig5", "probe.png")
    target = render(2, t2, tmp)["nodes_drawn"]
    found = {2: (t2, target, 0)}
    for q in FIG5_QS[1:]:
        # nodes_drawn falls as the threshold rises; the Lq error of a node is >= its L2 error,
        # so the threshold for q is at least t2. Bracket, then bisect on log scale.
        n0 = render(q, t2, tmp)["nodes_drawn"]
        steps = 1
        best = (t2, n0)
        lo = hi = t2
        if n0 > target:          # usual case: raise the threshold until too few nodes
            while steps < 30:
                lo, hi = hi, hi * 2
                n = render(q, hi, tmp)["nodes_drawn"]
                steps += 1
                if abs(n - target) < abs(best[1] - target):
                    best = (hi, n)
                if n <= target:
                    break
        elif n0 < target:        # lower it until too many nodes
            while steps < 30:
                hi, lo = lo, lo / 2
                n = render(q, lo, tmp)["nodes_drawn"]
                steps += 1
                if abs(n - target) < abs(best[1] - target):
                    best = (lo, n)
                if n >= target:
                    break
        while abs(best[1] - target) > FIG5_TOL * target and steps < 40:
            mid = math.sqrt(lo * hi)
            n = render(q, mid, tmp)["nodes_drawn"]
            steps += 1
            if abs(n - target) < abs(best[1] - target):
                best = (mid, n)
            if n > target:
                lo = mid
            else:
                hi = mid
        found[q] = (best[0], best[1], steps)
    rows, out = [], []
    for q in FIG5_QS:
        t, n, steps = found[q]
        png = R("fig5_q%d.png" % q)
        ms = []
        for _ in range(c.reps):
            j = render(q, t, png)
            ms.append(j["render_ms"])
        d = run_json("fig5", [c.mdtrender, "diff", std, png, "--json"])
        out.append({"q": q, "threshold": t, "nodes_drawn": j["nodes_drawn"], "target": target,
                    "search_renders": steps, "render_ms": median(ms), "render_runs": ms,
                    "diff": d})
        rows.append([q, "%.4g" % t, j["nodes_drawn"], "%+.1f %%" % (100.0 * (j["nodes_drawn"] -
                                                                    target) / target),
                     "%.1f" % median(ms), "%.2f" % d.get("rme2", float("nan")),
                     "%g" % d.get("mae", float("nan")), d.get("level", "–"),
                     "[fig5_q%d.png](fig5_q%d.png)" % (q, q)])
    save_json("fig5.json", {"standard": std_j, "level_sweep": sw, "rows": out})
    write_csv(R("fig5.csv"), ["q", "threshold_sigma", "nodes_drawn", "target_nodes",
                              "render_ms", "rme2", "mae", "level"],
              [[r["q"], r["threshold"], r["nodes_drawn"], r["target"], r["render_ms"],
                r["diff"].get("rme2"), r["diff"].get("mae"), r["diff"].get("level")]
               for r in out])
    os.remove(tmp)
    gnuplot("montage.gp", {"outfile": R("fig5_montage.png"), "img0": std,
                           "img1": R("fig5_q2.png"), "img2": R("fig5_q6.png"),
                           "img3": R("fig5_q12.png"),
                           "t0": "error 0 (standard image)",
                           "t1": "q = 2, level %d" % FIG5_LEVEL,
                           "t2": "q = 6, same node count", "t3": "q = 12, same node count",
                           "w": int(size)})
    with open(R("fig5.md"), "w") as f:
        f.write("# Figure 5 reproduced: nodal error exponent\n\n"
                "`%s` with the voxel mean model, one lossless file per exponent q "
                "(`mdtcodec compress --model mean --error 0 --norm q`: the stored nodal error "
                "is the L_q mean of §4.3). The q = 2 threshold is the one `mdtrender sweep` "
                "finds for image error level %d; for q = 6 and 12 the threshold is searched "
                "(bracket, then bisection on a log scale) until `mdtrender --json` draws the "
                "same number of nodes as q = 2 within %g %%. Render time is the median of %d "
                "renders; RME2/MAE/level are `mdtrender diff` against the standard image "
                "(error 0, %d nodes drawn). Images %s².\n\n"
                % (v["name"], FIG5_LEVEL, 100 * FIG5_TOL, c.reps, std_j["nodes_drawn"], size))
        f.write(md_table(["q", "threshold (σ)", "nodes drawn", "vs q = 2", "render (ms)",
                          "RME2", "MAE", "level", "image"], rows))
        f.write("\n![standard, q = 2, q = 6, q = 12](fig5_montage.png)\n\n"
                "Standard image: [fig5_standard.png](fig5_standard.png).\n")


# ====================================================================== gnuplot
def gnuplot(script, params):
    gp = os.path.join(os.path.dirname(os.path.abspath(__file__)), script)
    ex = "; ".join("%s=%s" % (k, ('"%s"' % v) if isinstance(v, str) else repr(v))
                   for k, v in params.items())
    run("plots", ["gnuplot", "-e", ex, gp])


if __name__ == "__main__":
    if len(sys.argv) != 2:
        die("usage: tables.py SECTION")
    fn = {"prepare": prepare, "table2": table2, "table3": table3, "rd": rd, "speed": speed,
          "fourd": fourd, "fig5": fig5}.get(sys.argv[1])
    if fn is None:
        die("unknown section " + sys.argv[1])
    fn()
    import resource
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    me = resource.getrusage(resource.RUSAGE_SELF)
    with open(W("cputimes.txt"), "a") as f:
        f.write("%s %.1f\n" % (sys.argv[1], ru.ru_utime + ru.ru_stime + me.ru_utime +
                                me.ru_stime))
