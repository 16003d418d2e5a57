"""Runs build/bin/mdt_bench for one make_tables section: logs the command (and, afterwards,
the CPU time of the run) under $MDT_WORK when make_tables.sh set it, and writes the JSON
output to `raw`."""
import os
import resource
import subprocess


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
