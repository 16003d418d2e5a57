#!/usr/bin/env python3
"""Volumes that went through decimal text, lossless: what the scaled codec's Signed_Zero
(format-spec/mdt-format.md §7.6) saves. A text export writes a small
negative value as "-0.000", which a parser reads as -0: a float that is no multiple k * step
(T(0 * step) is +0), so before Signed_Zero a single one kept the whole page from the scaled codec.

Each volume is written as text with three decimals and parsed back into float32, the way a
CSV or ASCII-grid pipeline hands it over: Python formats every sample with '%.3f' and parses
it with float() (binary64, correctly rounded), then rounds it to float32. The volumes:
  - each 3-D integer volume of ../shared/data ($MDT_DATA) times -0.01 (a calibration with a
    negative factor: its zeros, the background of most scans, become "-0.000");
  - Marschner-Lobb at 64^3 less 0.5 and Gaussian blobs at 40^3 less 0.3 (`mdtcodec synth`),
    smooth fields that cross zero, so text of them holds many "-0.000".
Each is compressed with `mdtcodec compress --error 0` (default options); so is its twin with
every -0 turned to +0 (what storing the sign of zero costs), and, with --old, the volume with
OLD_MDTCODEC (a build from before Signed_Zero). zstd -19 of the float bytes
alongside. Every file is decoded and compared bit for bit with its source. --write also writes
bench/results/decimal_text.md (make tables, section 'decimals').

    bench/decimal_text.py BUILD_DIR [--old OLD_MDTCODEC] [--write]
"""
import array
import os
import struct
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables"))
from scriptrun import command_line_old, nhdr_fields, run, run_json, scratch, shared_data, write_results  # noqa: E402

CODES = {"uchar": "B", "unsigned char": "B", "uint8": "B", "uint8_t": "B", "signed char": "b", "int8": "b",
         "short": "h", "int16": "h", "ushort": "H", "unsigned short": "H", "uint16": "H"}
NEG_ZERO = struct.pack("<f", -0.0)


def write_f32(work, name, dims, values):
    raw = os.path.join(work, name + ".raw")
    values.tofile(open(raw, "wb"))
    hdr = os.path.join(work, name + ".nhdr")
    with open(hdr, "w") as f:
        f.write("NRRD0004\ntype: float\ndimension: %d\nsizes: %s\nencoding: raw\nendian: little\n"
                "data file: %s\n" % (len(dims), " ".join(map(str, dims)), os.path.basename(raw)))
    return hdr, raw


def through_text(values):
    """float32 of float('%.3f' % v) for each v: the text round trip."""
    return array.array("f", (float("%.3f" % v) for v in values))


def size_and_exact(mdtcodec, hdr, raw, work):
    out = os.path.join(work, "x.mdt")
    back = os.path.join(work, "back.raw")
    run([mdtcodec, "compress", hdr, out, "--error", "0", "-q"])
    run([mdtcodec, "decompress", out, back, "-q"])
    with open(back, "rb") as a, open(raw, "rb") as b:
        same = a.read() == b.read()
    return os.path.getsize(out), same, out


def volumes(mdtcodec, work):
    """(name, dims, float32 values before the text) of every volume of the table."""
    data = shared_data()
    for nhdr in sorted(f for f in os.listdir(data) if f.endswith(".nhdr")):
        fl = nhdr_fields(os.path.join(data, nhdr))
        dims = [int(x) for x in fl["sizes"].split()]
        code = CODES.get(fl["type"].lower())
        if len(dims) != 3 or code is None or fl.get("encoding", "raw") != "raw":
            continue
        with open(os.path.join(data, fl["data file"]), "rb") as f:
            ints = array.array(code, f.read())
        if fl.get("endian", "little") == "big" and ints.itemsize > 1:
            ints.byteswap()
        yield nhdr[:-5] + " x -0.01", dims, array.array("d", (x * -0.01 for x in ints))
    for kind, size, shift in (("marschner-lobb", 64, 0.5), ("blobs", 40, 0.3)):
        path = os.path.join(work, kind + ".raw")
        run([mdtcodec, "synth", kind, path, "--size", str(size), "--type", "f32"])
        vals = array.array("f")
        vals.frombytes(open(path, "rb").read())
        yield "%s %d^3 - %g" % (kind, size, shift), [size] * 3, array.array("d", (v - shift for v in vals))


def main():
    mdtcodec, old, write = command_line_old(__doc__)
    work = scratch("decimals")
    rows = []
    for name, dims, before in volumes(mdtcodec, work):
        text = through_text(before)
        b = text.tobytes()
        zeros = sum(1 for i in range(0, len(b), 4) if b[i:i + 4] == NEG_ZERO)
        twin = array.array("f", (v + 0.0 for v in text))  # -0 + 0 is +0; every other value kept
        hdr, raw = write_f32(work, "text", dims, text)
        r = {"name": name, "native": len(text) * 4, "zeros": zeros}
        r["now"], r["exact"], out = size_and_exact(mdtcodec, hdr, raw, work)
        info = run_json([mdtcodec, "info", out, "--pages", "--json"])
        r["signed"] = sum(1 for p in info["page_list"] if (p["scaled"] or {}).get("signed_zero"))
        r["mix"] = " ".join("%s %d" % kv for kv in sorted(info["codec_mix"].items()))
        thdr, traw = write_f32(work, "twin", dims, twin)
        r["twin"], same, _ = size_and_exact(mdtcodec, thdr, traw, work)
        r["exact"] &= same
        if old:
            r["old"], same, _ = size_and_exact(old, hdr, raw, work)
            r["exact"] &= same
        with open(raw, "rb") as f:
            r["zstd"] = len(subprocess.run(["zstd", "-19", "-q", "-c"], stdin=f, capture_output=True, check=True).stdout)
        rows.append(r)
        print("%s: -0 %d (Signed_Zero pages %d), mdt %d (%s), +0 twin %d%s, zstd -19 %d, exact %s" % (
            name, zeros, r["signed"], r["now"], r["mix"], r["twin"], ", old %d" % r["old"] if old else "",
            r["zstd"], r["exact"]), file=sys.stderr)
    if not all(r["exact"] for r in rows):
        sys.exit("decimal_text: a file did not decode to its source bit for bit")
    if write:
        head = "| volume | samples | \"-0.000\" | Signed_Zero pages | mdt file | codec mix | +0 twin |"
        rule = "|---|--:|--:|--:|--:|---|--:|"
        if old:
            head += " old build | old / now |"
            rule += "--:|--:|"
        head += " zstd -19 | zstd / mdt |"
        rule += "--:|--:|"
        lines = [head, rule]
        for r in rows:
            line = "| %s | %d | %d | %d | %d | %s | %d |" % (r["name"], r["native"] // 4, r["zeros"], r["signed"],
                                                            r["now"], r["mix"], r["twin"])
            if old:
                line += " %d | %.2f |" % (r["old"], r["old"] / r["now"])
            line += " %d | %.2f |" % (r["zstd"], r["zstd"] / r["now"])
            lines.append(line)
        intro = ("Volumes written as text with three decimals and parsed back into float32 (`'%.3f'`, then "
                 "`float()` and a rounding to float32), lossless (`mdtcodec compress --error 0`, default "
                 "options). \"-0.000\": the samples that came back as -0; Signed_Zero pages: the scaled pages "
                 "that store them (mdt-format.md §7.6). +0 twin: the same volume with "
                 "every -0 turned to +0, compressed the same way"
                 + ("; old build: the volume with OLD_MDTCODEC, a build from before Signed_Zero" if old else "")
                 + ". Every file decodes bit for bit to its source.")
        write_results("decimal_text.md", "Decimal text with negative zeros",
                      "bench/decimal_text.py build" + (" --old OLD_MDTCODEC" if old else ""), intro, lines)


if __name__ == "__main__":
    main()
