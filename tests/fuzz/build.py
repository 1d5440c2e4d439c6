"""Build and run the libFuzzer harnesses of tests/fuzz/ (clang, libFuzzer, ASan + UBSan).

    python -m tests.fuzz.build build                 # build/fuzz/<hash>/{step,components}_{double,float}
    python -m tests.fuzz.build regress               # run every corpus file once (the regression set)
    python -m tests.fuzz.build campaign SECONDS [STEP]  # each harness SECONDS (step: STEP), growing build/fuzz/corpus
    python -m tests.fuzz.build coverage              # line/branch coverage of generated/ over the corpora

The generated C is compiled once per precision (objects cached by a hash of the sources and
flags), at -O1: clang -O2 takes a minute on bdq_condense.c alone.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GENERATED = ROOT / "generated"
FUZZ_DIR = Path(__file__).resolve().parent
CORPUS = FUZZ_DIR / "corpus"  # the committed regression corpus (make_corpus.py + findings)
BUILD = ROOT / "build" / "fuzz"
HARNESSES = ("step", "components")
PRECISIONS = ("double", "float")
SAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
CFLAGS = ["-O1", "-g", "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wno-unused-function"]
COV = ["-fprofile-instr-generate", "-fcoverage-mapping"]


def clang() -> str | None:
    for name in ("clang", "clang-14"):
        p = shutil.which(name)
        if p:
            return p
    return None


def missing_reason() -> str | None:
    """None if clang can build a libFuzzer binary here, else why not."""
    cc = clang()
    if cc is None:
        return "clang is not installed (Debian: apt-get install clang libclang-rt-14-dev; .ci/run does)"
    probe = BUILD / "probe"
    probe.mkdir(parents=True, exist_ok=True)
    src = probe / "p.c"
    src.write_text(
        "#include <stdint.h>\n#include <stddef.h>\n"
        "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n"
    )
    r = subprocess.run(
        [cc, "-fsanitize=fuzzer,address,undefined", str(src), "-o", str(probe / "p")], capture_output=True, text=True
    )
    if r.returncode != 0:
        return f"clang cannot link libFuzzer (libclang-rt-14-dev missing?): {r.stderr.strip()[:200]}"
    return None


def _key(extra: list[str]) -> str:
    h = hashlib.sha256()
    for p in sorted(GENERATED.glob("bdq_*.[ch]")) + sorted(FUZZ_DIR.glob("*.[ch]")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    h.update(" ".join(CFLAGS + SAN + extra).encode())
    return h.hexdigest()[:16]


def build(coverage: bool = False) -> dict:
    """{(harness, precision): path} of the built binaries (cached)."""
    cc = clang()
    if cc is None:
        raise RuntimeError(missing_reason())
    extra = COV if coverage else []
    out = BUILD / (("cov-" if coverage else "") + _key(extra))
    bins = {(h, p): out / f"{h}_{p}" for h in HARNESSES for p in PRECISIONS}
    if all(b.exists() for b in bins.values()):
        return bins
    out.mkdir(parents=True, exist_ok=True)
    sources = sorted(GENERATED.glob("bdq_*.c"))
    jobs = []
    for p in PRECISIONS:
        (out / p).mkdir(exist_ok=True)
        for s in sources:
            jobs.append(
                [
                    cc,
                    *CFLAGS,
                    *SAN,
                    *extra,
                    "-fsanitize=fuzzer-no-link",
                    f"-I{GENERATED}",
                    f"-DBDQ_REAL_IS_FLOAT={int(p == 'float')}",
                    "-c",
                    str(s),
                    "-o",
                    str(out / p / (s.stem + ".o")),
                ]
            )
    _run_all(jobs)
    links = []
    for (h, p), b in bins.items():
        objs = sorted(str(o) for o in (out / p).glob("*.o"))
        links.append(
            [
                cc,
                *CFLAGS,
                *SAN,
                *extra,
                "-fsanitize=fuzzer",
                f"-I{GENERATED}",
                f"-DBDQ_REAL_IS_FLOAT={int(p == 'float')}",
                str(FUZZ_DIR / f"fuzz_{h}.c"),
                *objs,
                "-lm",
                "-o",
                str(b),
            ]
        )
    _run_all(links)
    return bins


def _run_all(cmds: list[list[str]]) -> None:
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as ex:
        for cmd, r in zip(cmds, ex.map(lambda c: subprocess.run(c, capture_output=True, text=True), cmds), strict=True):
            if r.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd[-3:])}: {r.stderr[-2000:]}")


def corpus_files(harness: str) -> list[Path]:
    return sorted((CORPUS / harness).glob("*"))


def regress(bins: dict | None = None) -> list[tuple]:
    """Run every committed corpus input once on every binary; [(harness, precision, rc, tail)]."""
    bins = bins or build()
    res = []
    for (h, p), b in sorted(bins.items()):
        files = [str(f) for f in corpus_files(h)]
        r = subprocess.run([str(b), "-runs=1", *files], capture_output=True, text=True, timeout=600)
        res.append((h, p, r.returncode, r.stderr[-3000:], len(files)))
    return res


def campaign(
    seconds: float, bins: dict | None = None, work: Path | None = None, seed: int = 1, step_seconds: float | None = None
) -> list[dict]:
    """Fuzz each binary `seconds` (libFuzzer's -max_total_time; the step harness `step_seconds`
    if given), one after the other, from the committed corpus plus a working corpus; returns the
    libFuzzer statistics of each run."""
    bins = bins or build()
    work = work or (BUILD / "corpus")
    stats = []
    for (h, p), b in sorted(bins.items()):
        secs = step_seconds if (h == "step" and step_seconds is not None) else seconds
        wd = work / f"{h}_{p}"
        wd.mkdir(parents=True, exist_ok=True)
        art = BUILD / "artifacts" / f"{h}_{p}"
        art.mkdir(parents=True, exist_ok=True)
        cmd = [
            str(b),
            f"-max_total_time={int(secs)}",
            f"-seed={seed}",
            "-max_len=512",
            "-timeout=10",
            "-rss_limit_mb=2048",
            "-print_final_stats=1",
            f"-artifact_prefix={art}/",
            str(wd),
            str(CORPUS / h),
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=secs * 3 + 120)
        st = {"harness": h, "precision": p, "returncode": r.returncode, "seconds": secs}
        for line in r.stderr.splitlines():
            if line.startswith("stat::"):
                k, v = line[6:].split(":", 1)
                st[k.strip()] = int(v.strip())
            if " DONE " in line or line.startswith("#") and "cov:" in line:
                parts = line.split()
                if "cov:" in parts:
                    st["cov"] = int(parts[parts.index("cov:") + 1])
        if r.returncode != 0:
            st["failure"] = r.stderr[-3000:]
        stats.append(st)
    return stats


def coverage(work: Path | None = None) -> dict:
    """Line and branch coverage of generated/*.c over the committed and the working corpora."""
    bins = build(coverage=True)
    work = work or (BUILD / "corpus")
    profs = []
    for (h, p), b in sorted(bins.items()):
        prof = b.parent / f"{h}_{p}.profraw"
        dirs = [str(CORPUS / h)] + ([str(work / f"{h}_{p}")] if (work / f"{h}_{p}").exists() else [])
        files = [str(f) for d in dirs for f in sorted(Path(d).glob("*"))]
        env = {**os.environ, "LLVM_PROFILE_FILE": str(prof)}
        subprocess.run([str(b), "-runs=1", *files], capture_output=True, env=env, timeout=3600)
        profs.append(prof)
    tool = lambda n: shutil.which(n) or shutil.which(n + "-14")  # noqa: E731
    merged = bins[("step", "double")].parent / "all.profdata"
    subprocess.run([tool("llvm-profdata"), "merge", "-sparse", *map(str, profs), "-o", str(merged)], check=True)
    objs = [str(b) for b in bins.values()]
    r = subprocess.run(
        [
            tool("llvm-cov"),
            "export",
            "-summary-only",
            objs[0],
            *sum((["-object", o] for o in objs[1:]), []),
            f"-instr-profile={merged}",
            *map(str, sorted(GENERATED.glob("bdq_*.c"))),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(r.stdout)["data"][0]
    per = {
        Path(f["filename"]).name: {
            "lines": f["summary"]["lines"]["percent"],
            "branches": f["summary"]["branches"]["percent"],
        }
        for f in data["files"]
        if Path(f["filename"]).parent == GENERATED
    }
    tot = data["totals"]
    return {
        "lines_percent": tot["lines"]["percent"],
        "branches_percent": tot["branches"]["percent"],
        "lines": [tot["lines"]["covered"], tot["lines"]["count"]],
        "branches": [tot["branches"]["covered"], tot["branches"]["count"]],
        "files": per,
    }


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    reason = missing_reason()
    if reason:
        print(f"fuzz: {reason}", file=sys.stderr)
        return 1
    cmd = argv[0]
    if cmd == "build":
        for k, v in build().items():
            print(k, v)
        return 0
    if cmd == "regress":
        bad = 0
        for h, p, rc, tail, n in regress():
            print(f"{h}/{p}: {n} corpus inputs, exit {rc}")
            if rc:
                bad += 1
                print(tail, file=sys.stderr)
        return 1 if bad else 0
    if cmd == "campaign":
        secs = float(argv[1]) if len(argv) > 1 else 600.0
        stats = campaign(secs, step_seconds=float(argv[2]) if len(argv) > 2 and argv[2] else None)
        out = ROOT / "out" / "fuzz"
        out.mkdir(parents=True, exist_ok=True)
        cov = coverage()
        (out / "campaign.json").write_text(json.dumps({"runs": stats, "coverage": cov}, indent=2) + "\n")
        for st in stats:
            print(
                f"{st['harness']}/{st['precision']}: {st.get('number_of_executed_units', '?')} executions, "
                f"cov {st.get('cov', '?')}, exit {st['returncode']}"
            )
        print(
            f"coverage of generated/: {cov['lines_percent']:.1f} % lines, {cov['branches_percent']:.1f} % "
            f"branches -> {out / 'campaign.json'}"
        )
        return 1 if any(st["returncode"] for st in stats) else 0
    if cmd == "coverage":
        print(json.dumps(coverage(), indent=2))
        return 0
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
