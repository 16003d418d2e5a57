#!/usr/bin/env python3
"""Write bench/results/README.md: machine, date, commit, run times, and for every table and
plot the commands that made it (copied in full to bench/results/commands/)."""
import datetime
import json
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import ctx, ROOT  # noqa: E402


def sh(cmd, strip=True):
    try:
        out = subprocess.run(cmd, shell=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             cwd=ROOT).stdout.decode()
        return out.strip() if strip else out
    except OSError:
        return "?"


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


# file -> (section, what it is)
FILES = [
    ("volumes.md", "prepare", "the volumes: dims, type, σ (`mdtcodec info --json`)"),
    ("volumes.csv", "prepare", "the same as CSV"),
    ("table2.md", "table2", "Table 2: space ratios, paper accounting and file bytes, "
     "+ importance/region rows"),
    ("table2.csv", "table2", "every Table 2 row (all codecs, nodes, errors)"),
    ("headsq_importance.tf", "table2", "the importance transfer function of the "
     "importance/region rows"),
    ("table3.md", "table3", "Table 3: build time, render time per image error level, speedups"),
    ("table3.csv", "table3", "every sweep level (threshold, time, RME2, MAE, nodes, bytes)"),
    ("table3_speedup.png", "table3", "plot: speedup against image error level"),
    ("rd.md", "rd", "rate–distortion tables per volume"),
    ("rd.csv", "rd", "every rate–distortion point"),
    ("rd_psnr_*.png", "rd", "plots: bits/sample vs PSNR per volume"),
    ("rd_maxerr_*.png", "rd", "plots: bits/sample vs max abs error (σ) per volume"),
    ("headline.md", "rd", "headline: mdt vs zstd -19 vs zfp ratios at lossless / 0.01σ / 0.1σ"),
    ("headline.csv", "rd", "the same as CSV"),
    ("speed.md", "speed", "encode/decode MB/s, mdt vs zfp, zstd, gzip"),
    ("speed.csv", "speed", "the same with every timed run"),
    ("speed_all.md", "speed", "mdt encode/decode MB/s on every 3-D volume at each headline bound, "
     "with zstd -19"),
    ("speed_all.csv", "speed", "the same as CSV"),
    ("speed_library.md", "library", "in-memory encode/decode MB/s per encoder effort on the 256³-class "
     "volumes, with zstd -3 / -19 (`mdt_bench --benchmark_filter=BM_Speed`)"),
    ("speed_library.json", "library", "the benchmark's JSON output"),
    ("random_access.md", "random", "1/8 region decode: share of the file read, page independence and "
     "record costs, the region coded alone, every page height "
     "(`mdt_bench`, BM_Codec_PageCost and BM_Codec_PageHeightSweep)"),
    ("random_access.json", "random", "the benchmark's JSON output"),
    ("corner_reads.md", "corners", "each of the eight 1/8 regions' read at every page height, shared "
     "volumes (`bench/corner_reads.py`)"),
    ("corner_reads_synthetic.md", "corners", "the same on generated volumes of awkward sizes, automatic "
     "pages and `--page-budget 10`"),
    ("aligned_reads.md", "aligned", "the centred tree (`--centred-tree`) against the plain one: sizes and "
     "every 1/8 region's read (`bench/aligned_reads.py`)"),
    ("aligned_reads_synthetic.md", "aligned", "the same on the generated volumes"),
    ("slice_reads.md", "slices", "3-D views of a 4-D series: a time step's and a z plane's read per "
     "bound and page height (`bench/slice_reads.py`)"),
    ("orthant_lz.md", "lz", "what splitting a volume into halves and orthants costs `xz -9e`, no mdt "
     "involved (`bench/orthant_lz.py`)"),
    ("scaled_floats.md", "scaled", "float32 copies of the integer volumes, lossless: the scaled codec "
     "against the float codecs (`bench/scaled_floats.py`)"),
    ("decimal_text.md", "decimals", "volumes through three-decimal text, lossless: what storing -0 "
     "(the scaled codec's Signed_Zero) saves (`bench/decimal_text.py`)"),
    ("zoom_reads.md", "zoom", "close-up views: the pages, bytes and nodes a zoomed `mdtrender` frame "
     "needs, the camera's clipping at work (`bench/zoom_reads.py`)"),
    ("fourd.md", "fourd", "one 4-D tree vs one 3-D tree per time step"),
    ("fourd.csv", "fourd", "the same with both codecs"),
    ("fig5.md", "fig5", "Figure 5: nodal error exponent q = 2, 6, 12 at equal node count"),
    ("fig5.csv", "fig5", "the same as CSV"),
    ("fig5_*.png", "fig5", "images: standard, q = 2 / 6 / 12, and the montage"),
    ("runs.json", "all", "which run (date, commit, time) made each section's files"),
]


def examples(section, limit=6):
    """The first command of each distinct tool/subcommand in a section's log."""
    path = os.path.join(ctx().work, "commands", section + ".txt")
    if not os.path.exists(path):  # a partial rerun: the copy kept from the run that made it
        path = os.path.join(ctx().results, "commands", section + ".txt")
    if not os.path.exists(path):
        return [], 0
    with open(path) as f:
        lines = [l.rstrip("\n") for l in f if l.strip()]
    seen, out = set(), []
    for l in lines:
        w = l.split()
        key = (os.path.basename(w[0]), w[1] if len(w) > 1 and not w[1].startswith("-") else "",
               " ".join(x for x in w if x in ("-R", "-a", "-r", "-19", "-9", "-d", "sweep",
                                             "--record-height", "--importance", "--slice")))
        if key in seen:
            continue
        seen.add(key)
        out.append(l)
        if len(out) >= limit:
            break
    return out, len(lines)


def main():
    c = ctx()
    res = c.results
    # copy the command logs
    cdir = os.path.join(res, "commands")
    os.makedirs(cdir, exist_ok=True)
    for n in sorted(os.listdir(os.path.join(c.work, "commands"))):
        shutil.copy(os.path.join(c.work, "commands", n), os.path.join(cdir, n))
    timings = []
    tp = os.path.join(c.work, "timings.txt")
    if os.path.exists(tp):
        with open(tp) as f:
            timings = [l.split() for l in f if l.strip()]
    head_end = sh("git rev-parse HEAD")
    rc = os.path.join(c.work, "run_commit.txt")
    if os.path.exists(rc):   # recorded by make_tables.sh before the run
        with open(rc) as f:
            lines = f.read().splitlines()
        commit, status = (lines[0] if lines else "unknown"), lines[1:]
    else:
        commit = head_end
        status = sh("git status --porcelain --untracked-files=no", strip=False).splitlines()
    # modified tracked files outside bench/ (the sources the measured binaries were built from)
    dirty = [l[3:] for l in status if len(l) > 3 and not l[3:].startswith("bench/")]
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    vers = {
        "mdtcodec": sh("'%s' --version" % c.mdtcodec).splitlines()[0:1],
        "zfp": sh("zfp 2>&1 | head -1").splitlines()[0:1],
        "zstd": sh("zstd --version").splitlines()[0:1],
        "gzip": sh("gzip --version | head -1").splitlines()[0:1],
        "gnuplot": sh("gnuplot --version").splitlines()[0:1],
        "python3": sh("python3 --version").splitlines()[0:1],
        "kernel": sh("uname -srm").splitlines()[0:1],
    }
    load = sh("cat /proc/loadavg")
    L = []
    L.append("# bench/results — generated by `make tables`\n")
    L.append("Everything in this directory is written by `bench/make_tables.sh` "
             "(`make tables`); no figure is typed by hand. Do not edit; rerun instead.\n")
    L.append("## Machine and run\n")
    L.append("| | |\n|---|---|")
    # Which run made each section's files: a full `make tables` starts this record afresh, a
    # partial one (MDT_SECTIONS) updates only the sections it ran.
    runs_path = os.path.join(res, "runs.json")
    runs = {}
    if os.path.exists(runs_path):
        with open(runs_path) as f:
            runs = json.load(f)
    cpu_now = {}
    cp0 = os.path.join(c.work, "cputimes.txt")
    if os.path.exists(cp0):
        with open(cp0) as f:
            for l in f:
                if l.strip():
                    a, b = l.split()
                    cpu_now[a] = cpu_now.get(a, 0.0) + float(b)
    for a, b in timings:
        if a != "total":
            runs[a] = {"date": now, "commit": commit[:12], "dirty": dirty,
                       "wall_s": float(b), "cpu_s": cpu_now.get(a)}
    with open(runs_path, "w") as f:
        json.dump(runs, f, indent=1, sort_keys=True)
    L.append("| date of this run | %s |" % now)
    L.append("| commit | `%s`%s |" % (commit, " — working tree differs outside bench/: %s" %
                                       ", ".join("`%s`" % d for d in dirty) if dirty else
                                       " (no changes outside bench/)"))
    if head_end != commit:
        L.append("| HEAD at the end of the run | `%s` — commits landed while it ran; the "
                 "figures are from the binaries built at the start: `git log %s..%s` |"
                 % (head_end, commit[:7], head_end[:7]))
    L.append("| nproc | %d |" % os.cpu_count())
    L.append("| CPU | %s |" % cpu_model())
    L.append("| load average at the end | %s |" % load)
    for k, v in vers.items():
        L.append("| %s | %s |" % (k, v[0] if v else "?"))
    L.append("| build | `%s` (CMake Release) |" % os.path.relpath(c.build, ROOT))
    L.append("| data | `%s` |" % c.data)
    L.append("| repetitions | every timed figure is the median of %d runs |" % c.reps)
    L.append("")
    if runs:
        L.append("The run that made each section's files (`runs.json`): a partial rerun "
                 "(`MDT_SECTIONS=...`) replaces only its sections, so the sections can come "
                 "from different commits. Wall clock / CPU (user + sys of every process the "
                 "section ran), in seconds; wall time well above CPU time means the machine "
                 "was busy with other work.\n")
        L.append("| section | date | commit | wall (s) | CPU (s) |\n|---|---|---|--:|--:|")
        order = ["prepare", "table2", "fourd", "rd", "fig5", "table3", "speed", "library"]
        for a in sorted(runs, key=lambda k: order.index(k) if k in order else 99):
            r = runs[a]
            L.append("| %s | %s | `%s`%s | %s | %s |" % (
                a, r["date"], r["commit"][:7], " (+ local changes)" if r.get("dirty") else "",
                "%.1f" % r["wall_s"] if r.get("wall_s") else "–",
                "%.1f" % r["cpu_s"] if r.get("cpu_s") is not None else "–"))
        L.append("")
    L.append("## Method\n")
    L.append("- Sizes, node counts and errors are deterministic (one run each); every time is "
             "the median of %d repeated runs in this one `make tables` run, and every "
             "comparison (speedup, ratio to zstd or zfp) is a ratio of figures from the same "
             "run on the same bytes. The machine is shared, so absolute times vary between "
             "runs; the ratios are the result. The untimed sections run %d jobs in parallel; "
             "the timed ones (Table 3, speed, Figure 5 render times) run one at a time, under "
             "`nice`." % (c.reps, c.jobs))
    L.append("- Errors are relative to σ, the population standard deviation of the original "
             "volume. Table 2 and the 4-D comparison use the paper's L2 bounds (`--norm 2`); "
             "rate–distortion, the headline and speed use L∞ bounds (`--norm inf`), so that "
             "zfp's fixed-accuracy mode (`-a`) gets the same absolute tolerance.")
    L.append("- Generated volumes: `mdtcodec synth mandelbrot --size 256 --type f32` "
             "(mandelbrot256) and `mdtcodec synth marschner-lobb --size 64 --type f32` "
             "(marschner-lobb64), written to the scratch directory `%s`."
             % os.path.relpath(c.work, ROOT))
    L.append("")
    L.append("## Files and the commands that made them\n")
    L.append("Each section's complete command list (every command, in order, with its "
             "arguments) is in `commands/<section>.txt`; the plots are made by the gnuplot "
             "scripts in `bench/tables/` with the commands in `commands/plots.txt`. The section "
             "itself is `python3 bench/tables/tables.py <section>` with the environment set by "
             "`bench/make_tables.sh`.\n")
    L.append("| file | what | section |\n|---|---|---|")
    for name, sec, what in FILES:
        link = name if "*" in name else "[%s](%s)" % (name, name)
        L.append("| %s | %s | %s |" % (link, what, "every section" if sec == "all" else
                                        "`%s` ([commands](commands/%s.txt))" % (sec, sec)))
    L.append("")
    for sec in ["prepare", "table2", "table3", "rd", "speed", "fourd", "fig5", "plots"]:
        ex, n = examples(sec)
        if not n:
            continue
        L.append("### %s (%d commands)\n" % (sec, n))
        L.append("```sh")
        L.extend(ex)
        if n > len(ex):
            L.append("# ... %d more in commands/%s.txt" % (n - len(ex), sec))
        L.append("```\n")
    with open(os.path.join(res, "README.md"), "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
