#!/usr/bin/env python3
"""Float copies of integer volumes, lossless: what the scaled codec (format-spec/mdt-format.md
§7.6) saves. Each 3-D integer volume of ../shared/data ($MDT_DATA) is converted to float32 (what
a pipeline that stores everything as float hands over) and compressed with `mdtcodec compress
--error 0`: the integer volume itself, its float copy with the automatic codec choice, the
float copy with `--codec plain` (the general-purpose codecs, never the scaled one), and with
OLD_MDTCODEC (`--old`, a build from before the codec) for the same command; zstd -19 of the
float bytes alongside. Every float file is decoded and compared with its source. --write also
writes bench/results/scaled_floats.md (make tables, section 'scaled').

    bench/scaled_floats.py BUILD_DIR [--old OLD_MDTCODEC] [--write]
"""
import array
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import command_line_old, nhdr_fields, run, run_json, scratch, shared_data, write_results  # noqa: E402

CODES = {"uchar": "B", "unsigned char": "B", "uint8": "B", "uint8_t": "B", "signed char": "b", "int8": "b",
         "short": "h", "int16": "h", "ushort": "H", "unsigned short": "H", "uint16": "H"}


def size_of(mdtcodec, src, out, extra=()):
    run([mdtcodec, "compress", src, out, "--error", "0", "-q", *extra])
    return os.path.getsize(out)


def exact(mdtcodec, mdt, raw_path, work):
    back = os.path.join(work, "back.raw")
    run([mdtcodec, "decompress", mdt, back, "-q"])
    with open(back, "rb") as a, open(raw_path, "rb") as b:
        return a.read() == b.read()


def main():
    mdtcodec, old, write = command_line_old(__doc__)
    data = shared_data()
    work = scratch("scaled")
    rows = []
    for nhdr in sorted(f for f in os.listdir(data) if f.endswith(".nhdr")):
        path = os.path.join(data, nhdr)
        fl = nhdr_fields(path)
        dims = fl["sizes"].split()
        code = CODES.get(fl["type"].lower())
        if len(dims) != 3 or code is None or fl.get("encoding", "raw") != "raw":
            continue
        with open(os.path.join(data, fl["data file"]), "rb") as f:
            ints = array.array(code, f.read())
        if fl.get("endian", "little") == "big" and ints.itemsize > 1:
            ints.byteswap()
        floats = array.array("f", ints)
        name = nhdr[:-5]
        raw = os.path.join(work, name + "_f32.raw")
        with open(raw, "wb") as f:
            floats.tofile(f)
        hdr = os.path.join(work, name + "_f32.nhdr")
        with open(hdr, "w") as f:
            f.write("NRRD0004\ntype: float\ndimension: 3\nsizes: %s\nencoding: raw\nendian: little\n"
                    "data file: %s\n" % (" ".join(dims), os.path.basename(raw)))
        out = os.path.join(work, "x.mdt")
        r = {"name": name, "type": fl["type"], "native": len(floats) * 4}
        r["int"] = size_of(mdtcodec, path, out)
        r["auto"] = size_of(mdtcodec, hdr, out)
        info = run_json([mdtcodec, "info", out, "--json"])
        r["mix"] = " ".join("%s %d" % kv for kv in sorted(info["codec_mix"].items()))
        r["exact"] = exact(mdtcodec, out, raw, work)
        r["plain"] = size_of(mdtcodec, hdr, out, ["--codec", "plain"])
        r["exact"] &= exact(mdtcodec, out, raw, work)
        if old:
            r["old"] = size_of(old, hdr, out)
            r["exact"] &= exact(old, out, raw, work)
        with open(raw, "rb") as f:
            r["zstd"] = len(subprocess.run(["zstd", "-19", "-q", "-c"], stdin=f, capture_output=True, check=True).stdout)
        rows.append(r)
        print("%s: int %d, f32 auto %d (%s), plain %d%s, zstd -19 %d, exact %s" % (
            name, r["int"], r["auto"], r["mix"], r["plain"], ", old %d" % r["old"] if old else "", r["zstd"],
            r["exact"]), file=sys.stderr)
    if not rows:
        sys.exit("scaled_floats: no 3-D integer volume in %s" % data)
    if not all(r["exact"] for r in rows):
        sys.exit("scaled_floats: a float file did not decode to its source")
    if write:
        head = "| volume | source type | integer file | f32 file | f32 / integer | codec mix | f32 `--codec plain` |"
        rule = "|---|---|--:|--:|--:|---|--:|"
        if old:
            head += " f32, old build |"
            rule += "--:|"
        head += " zstd -19 of the f32 | ratio (f32 file) |"
        rule += "--:|--:|"
        lines = [head, rule]
        for r in rows:
            line = "| %s | %s | %d | %d | %.3f | %s | %d |" % (
                r["name"], r["type"], r["int"], r["auto"], r["auto"] / r["int"], r["mix"], r["plain"])
            if old:
                line += " %d |" % r["old"]
            line += " %d | %.2f |" % (r["zstd"], r["native"] / r["auto"])
            lines.append(line)
        intro = ("Each 3-D integer volume of the shared data as float32, lossless (`mdtcodec compress --error 0`, "
                 "default options): the automatic choice codes pages of whole numbers with the scaled codec "
                 "(mdt-format.md §7.6) as the integers they are. `--codec plain` never uses it"
                 + ("; `old build`: the same command with OLD_MDTCODEC, a build from before the codec" if old else "")
                 + ". Every float file decodes bit-exactly to its source. Ratio: native float32 bytes over the file.")
        write_results("scaled_floats.md", "Float copies of integer volumes",
                      "bench/scaled_floats.py build" + (" --old OLD_MDTCODEC" if old else ""), intro, lines)


if __name__ == "__main__":
    main()
