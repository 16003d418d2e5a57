"""For the stand-alone table scripts (bench/corner_reads.py, bench/slice_reads.py): runs the
tools, logging each command under $MDT_WORK/commands/$MDT_SECTION.txt when make_tables.sh
runs the script as a section, and writes a results file with a header naming the command,
the commit and the date."""
import datetime
import json
import os
import resource
import shlex
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RESULTS = os.path.join(ROOT, "bench", "results")


def command_line(doc):
    """sys.argv without --write, whether --write was given, and BUILD_DIR/bin/mdtcodec; exits with
    the script's doc when BUILD_DIR is missing."""
    args = [a for a in sys.argv[1:] if a != "--write"]
    if not args:
        sys.exit(doc)
    return args, len(args) < len(sys.argv) - 1, os.path.join(args[0], "bin", "mdtcodec")


def command_line_old(doc):
    """For scripts taking BUILD_DIR [--old OLD_MDTCODEC] [--write]: BUILD_DIR/bin/mdtcodec, the
    old mdtcodec or None, and whether --write was given; exits with the script's doc otherwise."""
    args = [a for a in sys.argv[1:] if a != "--write"]
    write = len(args) < len(sys.argv) - 1
    old = None
    if "--old" in args:
        i = args.index("--old")
        if i + 1 >= len(args):
            sys.exit(doc)
        old = args[i + 1]
        del args[i:i + 2]
    if len(args) != 1:
        sys.exit(doc)
    return os.path.join(args[0], "bin", "mdtcodec"), old, write


def shared_data():
    """$MDT_DATA, else ../shared/data beside the repository."""
    return os.environ.get("MDT_DATA", os.path.join(ROOT, "..", "shared", "data"))


def nhdr_fields(path):
    """The fields of a NRRD header, keys lower-cased (comment lines skipped)."""
    fields = {}
    with open(path, encoding="latin-1") as f:
        for line in f:
            line = line.strip()
            if ":" in line and not line.startswith("#"):
                k, v = line.split(":", 1)
                fields[k.strip().lower()] = v.strip().lstrip("=").strip()
    return fields


def scratch(name):
    """A fresh scratch directory under $TMPDIR for one run of a script."""
    d = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mdt-%s-%d" % (name, os.getpid()))
    os.makedirs(d, exist_ok=True)
    return d


def _log(cmd):
    work, section = os.environ.get("MDT_WORK"), os.environ.get("MDT_SECTION")
    if work and section:
        os.makedirs(os.path.join(work, "commands"), exist_ok=True)
        with open(os.path.join(work, "commands", section + ".txt"), "a") as f:
            f.write(" ".join(shlex.quote(c) for c in cmd) + "\n")


def run(cmd):
    """Runs cmd (a list), failing loudly; returns its stdout."""
    cmd = [str(c) for c in cmd]
    _log(cmd)
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit("command failed (exit %d): %s\n%s" % (p.returncode, " ".join(cmd), p.stderr))
    return p.stdout


def run_json(cmd):
    return json.loads(run(cmd))


def commit():
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip() or "unknown"


def write_results(name, title, command, intro, lines):
    """bench/results/<name>: '# title (`command` at COMMIT, DATE)', the intro, then lines."""
    os.makedirs(RESULTS, exist_ok=True)
    head = "# %s (`%s` at %s, %s)" % (title, command, commit(), datetime.date.today().isoformat())
    with open(os.path.join(RESULTS, name), "w") as f:
        f.write("\n".join([head, "", intro, ""] + lines) + "\n")
    work, section = os.environ.get("MDT_WORK"), os.environ.get("MDT_SECTION")
    if work and section:
        cpu = sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_CHILDREN),
                                                     resource.getrusage(resource.RUSAGE_SELF)))
        with open(os.path.join(work, "cputimes.txt"), "a") as f:
            f.write("%s %.1f\n" % (section, cpu))
