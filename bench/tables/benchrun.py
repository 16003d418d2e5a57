"""Runs build/bin/mdt_bench for one make_tables section: logs the command (and, afterwards,
the CPU time of the run) under $MDT_WORK when make_tables.sh set it, and writes the JSON
output to `raw`. `bench_section` is the whole set-up of a table script around it."""
import json
import os
import resource
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RESULTS = os.path.join(ROOT, "bench", "results")


def run_mdt_bench(build, section, bench_filter, raw, extra=()):
    cmd = [os.path.join(build, "bin", "mdt_bench"), "--benchmark_filter=" + bench_filter,
           "--benchmark_format=json", "--benchmark_out=" + raw, "--benchmark_out_format=json"] + list(extra)
    work = os.environ.get("MDT_WORK")
    if work:
        os.makedirs(os.path.join(work, "commands"), exist_ok=True)
        with open(os.path.join(work, "commands", section + ".txt"), "a") as f:
            f.write(" ".join(cmd) + "\n")
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    if work:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(os.path.join(work, "cputimes.txt"), "a") as f:
            f.write("%s %.1f\n" % (section, ru.ru_utime + ru.ru_stime))


def bench_section(script, section, bench_filter, name, extra=()):
    """For `script BUILD_DIR`: runs the benchmarks into bench/results/<name>.json and returns
    (their JSON, the short commit they ran at)."""
    if len(sys.argv) != 2:
        sys.exit("usage: %s BUILD_DIR" % script)
    os.makedirs(RESULTS, exist_ok=True)
    raw = os.path.join(RESULTS, name + ".json")
    run_mdt_bench(sys.argv[1], section, bench_filter, raw, extra)
    with open(raw) as f:
        data = json.load(f)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True).stdout.strip()
    return data, commit
