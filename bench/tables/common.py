"""Shared helpers for bench/tables/*.py (python3 standard library only).

Every external command goes through run() or timed(), which append the exact command line
to WORK/commands/<section>.txt, so bench/results/README.md can list what made each figure.
"""
import array
import csv
import json
import math
import os
import shlex
import statistics
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


class Ctx:
    """Paths and tools of one `make tables` run, from the environment set by make_tables.sh."""

    def __init__(self):
        env = os.environ
        self.build = env["MDT_BUILD"]
        self.data = env["MDT_DATA"]
        self.work = env["MDT_WORK"]
        self.results = env["MDT_RESULTS"]
        self.reps = int(env.get("MDT_REPS", "3"))
        self.jobs = int(env.get("MDT_JOBS", "2"))
        self.sweep_size = env.get("MDT_SWEEP_SIZE", "512")
        self.mdtcodec = os.path.join(self.build, "bin", "mdtcodec")
        self.mdtrender = os.path.join(self.build, "bin", "mdtrender")
        for d in (self.work, self.results, os.path.join(self.work, "commands")):
            os.makedirs(d, exist_ok=True)


CTX = None


def ctx():
    global CTX
    if CTX is None:
        CTX = Ctx()
    return CTX


def die(msg):
    print("make_tables: error: " + msg, file=sys.stderr)
    sys.exit(2)


def rel(p):
    """Path relative to the repository root when inside it (for the command logs)."""
    p = os.path.abspath(p)
    return os.path.relpath(p, ROOT) if p.startswith(ROOT + os.sep) else p


def _log(section, cmd, note=""):
    line = " ".join(c if c in (">", "<") else
                    shlex.quote(rel(c) if os.path.isabs(str(c)) else str(c)) for c in cmd)
    with open(os.path.join(ctx().work, "commands", section + ".txt"), "a") as f:
        f.write(line + (("   # " + note) if note else "") + "\n")


def run(section, cmd, stdout_path=None, stdin_path=None, check=True):
    """Run cmd (a list); return its stdout as text (or write it to stdout_path)."""
    cmd = [str(c) for c in cmd]
    _log(section, cmd + ([">", stdout_path] if stdout_path else []))
    out = open(stdout_path, "wb") if stdout_path else subprocess.PIPE
    inp = open(stdin_path, "rb") if stdin_path else subprocess.DEVNULL
    try:
        p = subprocess.run(cmd, stdout=out, stdin=inp, stderr=subprocess.PIPE)
    finally:
        if stdout_path:
            out.close()
        if stdin_path:
            inp.close()
    if check and p.returncode != 0:
        die("command failed (exit %d): %s\n%s" % (p.returncode, " ".join(cmd),
                                                  p.stderr.decode(errors="replace")))
    return "" if stdout_path else p.stdout.decode()


NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
TEXT_KEYS = {"input", "output", "a", "b", "in", "out", "file", "path", "name"}


def _numbers(x, key=None):
    """mdtcodec's JSON spells inf, -inf and NaN as strings (JSON has no number for them):
    back to floats, but never in a field that holds text such as a file name."""
    if isinstance(x, dict):
        return {k: _numbers(v, k) for k, v in x.items()}
    if isinstance(x, list):
        return [_numbers(v, key) for v in x]
    if isinstance(x, str) and x in NON_FINITE and key not in TEXT_KEYS:
        return NON_FINITE[x]
    return x


def run_json(section, cmd):
    txt = run(section, cmd)
    try:
        return _numbers(json.loads(txt))
    except ValueError:
        die("no JSON from: %s\n%s" % (" ".join(map(str, cmd)), txt[:2000]))


def timed(section, cmd, reps, stdout_path=None, stdin_path=None, note=""):
    """Median wall-clock seconds of `reps` runs of cmd (each a fresh process)."""
    cmd = [str(c) for c in cmd]
    _log(section, cmd + ([">", stdout_path] if stdout_path else []) +
         (["<", stdin_path] if stdin_path else []),
         note or "timed: median of %d runs" % reps)
    ts = []
    for _ in range(reps):
        out = open(stdout_path, "wb") if stdout_path else subprocess.DEVNULL
        inp = open(stdin_path, "rb") if stdin_path else subprocess.DEVNULL
        t0 = time.perf_counter()
        p = subprocess.run(cmd, stdout=out, stdin=inp, stderr=subprocess.PIPE)
        t1 = time.perf_counter()
        if stdout_path:
            out.close()
        if stdin_path:
            inp.close()
        if p.returncode != 0:
            die("command failed (exit %d): %s\n%s" % (p.returncode, " ".join(cmd),
                                                      p.stderr.decode(errors="replace")))
        ts.append(t1 - t0)
    return statistics.median(ts), ts


def median(xs):
    return statistics.median(xs)


# ---------------------------------------------------------------- volumes

TYPECODE = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i",
            "f32": "f", "f64": "d"}
TYPESIZE = {"u8": 1, "i8": 1, "u16": 2, "i16": 2, "u32": 4, "i32": 4, "f32": 4, "f64": 8}


def volume_info(path, section="volumes"):
    c = ctx()
    j = run_json(section, [c.mdtcodec, "info", path, "--json"])
    return j


def load_volumes(all_=False):
    """The volume list written by `prepare`; MDT_ONLY=a,b keeps only those (for trials)."""
    with open(os.path.join(ctx().work, "volumes.json")) as f:
        vols = json.load(f)
    only = os.environ.get("MDT_ONLY")
    if only and not all_:
        keep = only.split(",")
        vols = [v for v in vols if v["name"] in keep]
    return vols


def selected(name):
    only = os.environ.get("MDT_ONLY")
    return not only or name in only.split(",")


def vol_by_name(name):
    for v in load_volumes(all_=True):
        if v["name"] == name:
            return v
    die("no volume named " + name)


def raw_of(v):
    """The headerless sample file of a .nhdr volume (raw encoding, as in ../shared/data)."""
    d = os.path.dirname(v["path"])
    with open(v["path"]) as f:
        for line in f:
            if line.lower().startswith("data file:"):
                return os.path.join(d, line.split(":", 1)[1].strip())
    die("no 'data file' in " + v["path"])


def float32_copy(v, out_path):
    """Write the volume's samples as little-endian float32 (for zfp)."""
    if v["type"] == "f32":
        return raw_of(v)
    if os.path.exists(out_path):
        return out_path
    a = array.array(TYPECODE[v["type"]])
    with open(raw_of(v), "rb") as f:
        a.frombytes(f.read())
    if sys.byteorder != "little":
        a.byteswap()
    b = array.array("f", (float(x) for x in a))
    with open(out_path + ".tmp", "wb") as f:
        b.tofile(f)
    os.replace(out_path + ".tmp", out_path)
    return out_path


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(r)


def md_table(header, rows, align=None):
    out = ["| " + " | ".join(header) + " |"]
    if align is None:
        align = ["---"] + ["--:"] * (len(header) - 1)
    out.append("|" + "|".join(align) + "|")
    for r in rows:
        out.append("| " + " | ".join(str(x) for x in r) + " |")
    return "\n".join(out) + "\n"


def f3(x):
    if x is None:
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return "%.3f" % x


def g3(x):
    if x is None:
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    if x == 0:
        return "0"
    return "%.3g" % x


def save_json(name, obj):
    with open(os.path.join(ctx().work, name), "w") as f:
        json.dump(obj, f, indent=1)


def read_json(name):
    with open(os.path.join(ctx().work, name)) as f:
        return json.load(f)


def pmap(fn, items, jobs=None):
    """Run fn over items on `jobs` threads (each fn call runs external processes)."""
    from concurrent.futures import ThreadPoolExecutor
    jobs = jobs or ctx().jobs
    with ThreadPoolExecutor(max_workers=jobs) as ex:
        return list(ex.map(fn, items))
