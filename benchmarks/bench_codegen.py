#!/usr/bin/env python
"""Generated C controllers: step time, code and state size, agreement with the simulator.

For every controller id of the registry (designed at its default settling time; h = 1 ms)
and for double and float32:

* generate the C module (``throttlelab.codegen.generate_c``) and compile it with
  ``cc -std=c99 -pedantic -Wall -Wextra -Werror -O2`` (and ``-Os`` for the size);
* **size**: ``size -A`` of the module's object file: ``.text`` (code), ``.rodata``
  (the parameter vector), ``.data``/``.bss`` (always 0: no globals); the Berkeley
  ``text`` total (code + read-only data) as ``size`` prints it; ``sizeof(state)``;
* **time**: a C harness (separate translation unit, so the step is a real call, as on an
  ECU) replays the inputs of the simulator's step run (ref, measured angle, current; 2000
  samples) ``PASSES`` times per repeat (``init`` at the start of each pass), and reports
  ns per ``step`` call; median (and min) of ``REPEATS`` repeats;
* **agreement**: the harness's first pass writes its voltages; max |dV| against the
  simulator's ``voltage_V`` (double: expected 0; float32: see ``tests/test_codegen.py``).

Usage::

    python benchmarks/bench_codegen.py [--quick] [--out FILE] [--vs SRC ...] [--rounds R]

Writes ``benchmarks/results/bench_codegen.json`` (with a Markdown table under
``"markdown"``) and prints the table.

``--vs SRC`` (repeatable) compares builds, paired: SRC is the ``src`` folder of another
checkout (e.g. ``git worktree add /tmp/old COMMIT`` and ``--vs /tmp/old/src``); its
throttlelab generates the same controllers (in a subprocess with ``PYTHONPATH=SRC``),
compiled with the same flags and harness. Per controller and precision the harnesses of
this build and of every SRC run in turn, ``--rounds`` times, so that a drift of the shared
machine's speed hits all of them alike; the ratio (this build / SRC) is taken round by
round, its median is the controller's ratio, and the summary is the median and range of
those over the controllers. Written to ``results/bench_codegen_vs.json`` by default.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_codegen.json"
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@NAME@.h"

#define NS @NS@
extern const double bench_ref[NS], bench_angle[NS], bench_current[NS];

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#if @CUR@
#define ARGS(j) (@NAME@_real_t)bench_ref[j], (@NAME@_real_t)bench_angle[j], \
    (@NAME@_real_t)bench_current[j]
#else
#define ARGS(j) (@NAME@_real_t)bench_ref[j], (@NAME@_real_t)bench_angle[j]
#endif

int main(int argc, char **argv)
{
    int passes = atoi(argv[1]), repeats = atoi(argv[2]);
    double *t = malloc(sizeof(double) * (size_t)repeats);
    volatile double sink = 0.0;
    @NAME@_state_t s;
    FILE *f = fopen(argv[3], "w");
    int j, p, r;
    (void)argc;
    for (j = 0; j < NS; ++j) {
        if (j == 0) {
            @NAME@_init(&s, ARGS(0));
        }
        fprintf(f, "%.17g\n", (double)@NAME@_step(&s, ARGS(j)));
    }
    fclose(f);
    for (r = 0; r < repeats; ++r) {
        double t0 = now_ns(), acc = 0.0;
        for (p = 0; p < passes; ++p) {
            @NAME@_init(&s, ARGS(0));
            for (j = 0; j < NS; ++j) {
                acc += (double)@NAME@_step(&s, ARGS(j));
            }
        }
        t[r] = (now_ns() - t0) / ((double)passes * NS);
        sink += acc;
    }
    qsort(t, (size_t)repeats, sizeof(double), cmp);
    printf("%zu %.4f %.4f\n", sizeof(@NAME@_state_t), t[repeats / 2], t[0]);
    free(t);
    return sink == 12345.678;
}
"""


def _run(cmd: list[str], **kw) -> str:
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr}")
    return res.stdout


def _sections(obj: Path) -> dict[str, int]:
    out = _run(["size", "-A", str(obj)])
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    berkeley = _run(["size", str(obj)]).splitlines()[1].split()
    return {
        "text": sec.get(".text", 0),
        "rodata": sum(v for k, v in sec.items() if k.startswith(".rodata")),
        "data": sec.get(".data", 0),
        "bss": sec.get(".bss", 0),
        "berkeley_text": int(berkeley[0]),
    }


def _loadavg() -> list[float] | None:
    try:
        return [float(v) for v in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return None


def _inputs_c(r) -> str:
    def arr(name: str, values: np.ndarray) -> str:
        body = ",\n".join(
            ", ".join(repr(float(v)) for v in values[i : i + 6]) for i in range(0, values.size, 6)
        )
        return f"const double {name}[{values.size}] = {{\n{body}\n}};\n"

    return (
        arr("bench_ref", r.ref_rad)
        + arr("bench_angle", r.measured_angle_rad)
        + arr("bench_current", r.current_A)
    )


GENERATE_OTHER = r"""
import sys
from pathlib import Path
from throttlelab.codegen import generate_c
from throttlelab.controllers import REGISTRY, design
from throttlelab.params import default_params
p, out = default_params(), Path(sys.argv[1])
for cid, info in REGISTRY.items():
    d = design(cid, p, settling_time_s=info.default_settling_time_s)
    for prec, f32 in (("double", False), ("float32", True)):
        name = sys.argv[2] + cid.replace("-", "_") + ("_f32" if f32 else "_f64")
        folder = out / prec / cid
        folder.mkdir(parents=True)
        for fname, text in generate_c(d, p, float32=f32, name=name).items():
            (folder / fname).write_text(text)
"""


def _bench_exe(cc: str, src: Path, name: str, inputs: Path, n: int, cur: bool) -> Path:
    """Compile the timing harness of the module ``src/name.c``; the executable's path."""
    harness = src / "harness.c"
    harness.write_text(
        HARNESS.replace("@NAME@", name)
        .replace("@NS@", str(n))
        .replace("@CUR@", "1" if cur else "0")
    )
    exe = src / "bench"
    _run(
        [
            cc,
            *CFLAGS,
            "-O2",
            f"-I{src}",
            str(harness),
            str(src / f"{name}.c"),
            str(inputs),
            "-o",
            str(exe),
            "-lm",
        ]
    )
    return exe


def compare(args: argparse.Namespace, passes: int, repeats: int) -> int:
    """The paired comparison of this build with the builds of ``args.vs`` (module doc)."""
    import throttlelab as tl
    from throttlelab.codegen import generate_c, needs_current
    from throttlelab.controllers import REGISTRY, design

    p, sc = tl.default_params(), tl.build_scenario("step")
    builds = ["this", *[str(v) for v in args.vs]]
    rows = []
    load_start, t_start = _loadavg(), time.time()
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for k, src in enumerate(args.vs):
            env = {**os.environ, "PYTHONPATH": str(src)}
            subprocess.run(
                [sys.executable, "-c", GENERATE_OTHER, str(tmp / f"vs{k}"), "b_"],
                check=True,
                env=env,
            )
        for cid, info in REGISTRY.items():
            d = design(cid, p, settling_time_s=info.default_settling_time_s)
            r = tl.simulate(d, p, sc, options=tl.SimOptions(sensor="adc"))
            inputs = tmp / f"{cid}_inputs.c"
            inputs.write_text(_inputs_c(r))
            cur = needs_current(d)
            row: dict = {"id": cid}
            for prec, f32 in (("double", False), ("float32", True)):
                name = "b_" + cid.replace("-", "_") + ("_f32" if f32 else "_f64")
                mine = tmp / "this" / prec / cid
                mine.mkdir(parents=True)
                for fname, text in generate_c(d, p, float32=f32, name=name).items():
                    (mine / fname).write_text(text)
                folders = [mine, *[tmp / f"vs{k}" / prec / cid for k in range(len(args.vs))]]
                exes = [_bench_exe(args.cc, f, name, inputs, r.ref_rad.size, cur) for f in folders]
                times = np.empty((args.rounds, len(exes)))
                dv = []
                for j in range(args.rounds):
                    for b, exe in enumerate(exes):
                        vfile = exe.parent / "volts.txt"
                        out = _run([str(exe), str(passes), str(repeats), str(vfile)]).split()
                        times[j, b] = float(out[1])
                        if j == 0:
                            dv.append(float(np.max(np.abs(np.loadtxt(vfile) - r.voltage_V))))
                ratios = np.median(times[:, :1] / times[:, 1:], axis=0)
                row[prec] = {
                    "step_ns_median": dict(
                        zip(builds, np.median(times, axis=0).tolist(), strict=True)
                    ),
                    "ratio_this_over": dict(zip(builds[1:], ratios.tolist(), strict=True)),
                    "max_abs_dV_V": dict(zip(builds, dv, strict=True)),
                }
            rows.append(row)
            print(
                f"{cid:15s} "
                + "  ".join(
                    f"{prec} " + " ".join(f"{v:.3f}" for v in row[prec]["ratio_this_over"].values())
                    for prec in ("double", "float32")
                ),
                file=sys.stderr,
            )
    summary = {}
    for prec in ("double", "float32"):
        for b in builds[1:]:
            rs = np.array([row[prec]["ratio_this_over"][b] for row in rows])
            summary[f"{prec} vs {b}"] = {
                "median": float(np.median(rs)),
                "min": float(rs.min()),
                "max": float(rs.max()),
            }
    result = {
        "command": " ".join([Path(sys.argv[0]).name, *(argv_of(args))]),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t_start)),
        "total_wall_s": round(time.time() - t_start, 2),
        "loadavg": [load_start, _loadavg()],
        "setup": f"per controller and precision, {args.rounds} rounds of every build's harness "
        f"in turn; each run the median over {repeats} repeats of {passes} passes of the 2000 "
        "recorded samples (ns per step); ratio = this / other, median over the rounds",
        "summary": summary,
        "controllers": rows,
    }
    out_path = (
        args.out if args.out != DEFAULT_OUT else DEFAULT_OUT.with_name("bench_codegen_vs.json")
    )
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=1) + "\n")
    for key, v in summary.items():
        print(f"{key}: ratio median {v['median']:.3f} (min {v['min']:.3f}, max {v['max']:.3f})")
    return 0


def argv_of(args: argparse.Namespace) -> list[str]:
    """The command line of a comparison run (for the JSON)."""
    out = ["--quick"] if args.quick else []
    for v in args.vs:
        out += ["--vs", str(v)]
    return [*out, "--rounds", str(args.rounds)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="few repeats (smoke test)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--cc", default=shutil.which("cc") or "gcc")
    ap.add_argument(
        "--vs",
        type=Path,
        action="append",
        default=[],
        help="src folder of another checkout to compare with, paired",
    )
    ap.add_argument("--rounds", type=int, default=5, help="paired rounds (with --vs)")
    args = ap.parse_args(argv)
    passes, repeats = (20, 3) if args.quick else (200, 15)
    if args.vs:
        return compare(args, passes, repeats)

    import throttlelab as tl
    from throttlelab.codegen import generate_c, needs_current
    from throttlelab.controllers import REGISTRY, design

    t_start = time.time()
    load_start = _loadavg()
    p = tl.default_params()
    sc = tl.build_scenario("step")
    rows = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for cid, info in REGISTRY.items():
            d = design(cid, p, settling_time_s=info.default_settling_time_s)
            r = tl.simulate(d, p, sc, options=tl.SimOptions(sensor="adc"))
            inputs = tmp / f"{cid}_inputs.c"
            inputs.write_text(_inputs_c(r))
            row = {
                "id": cid,
                "settling_time_s": info.default_settling_time_s,
                "n_params": int(d.params.size),
                "n_states": d.n_states,
                "uses_current": needs_current(d),
            }
            for prec, f32 in (("double", False), ("float32", True)):
                name = "b_" + re.sub(r"\W", "_", cid) + ("_f32" if f32 else "_f64")
                src = tmp / prec / cid
                src.mkdir(parents=True)
                for fname, text in generate_c(d, p, float32=f32, name=name).items():
                    (src / fname).write_text(text)
                c_file = src / f"{name}.c"
                sizes = {}
                for opt in ("-O2", "-Os"):
                    obj = src / f"{name}{opt}.o"
                    _run([args.cc, *CFLAGS, opt, "-c", str(c_file), "-o", str(obj)])
                    sizes[opt.lstrip("-")] = _sections(obj)
                exe = _bench_exe(args.cc, src, name, inputs, r.ref_rad.size, needs_current(d))
                vfile = src / "volts.txt"
                out = _run([str(exe), str(passes), str(repeats), str(vfile)]).split()
                volts = np.loadtxt(vfile)
                row[prec] = {
                    "max_abs_dV_V": float(np.max(np.abs(volts - r.voltage_V))),
                    "step_ns_median": float(out[1]),
                    "step_ns_min": float(out[2]),
                    "state_bytes": int(out[0]),
                    "object_O2": sizes["O2"],
                    "object_Os": sizes["Os"],
                }
            rows.append(row)
            print(
                f"{cid:15s} double {row['double']['step_ns_median']:7.1f} ns  float32 "
                f"{row['float32']['step_ns_median']:7.1f} ns",
                file=sys.stderr,
            )

    md = [
        "| id | states | current | step ns (double) | step ns (float32) | .text B -O2 "
        "(double/float32) | .text B -Os | .rodata B (double/float32) | state B "
        "(double/float32) | max abs dV double [V] | max abs dV float32 [V] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        dd, ff = row["double"], row["float32"]
        md.append(
            f"| {row['id']} | {row['n_states']} | {'yes' if row['uses_current'] else 'no'} | "
            f"{dd['step_ns_median']:.1f} | {ff['step_ns_median']:.1f} | "
            f"{dd['object_O2']['text']}/{ff['object_O2']['text']} | "
            f"{dd['object_Os']['text']}/{ff['object_Os']['text']} | "
            f"{dd['object_O2']['rodata']}/{ff['object_O2']['rodata']} | "
            f"{dd['state_bytes']}/{ff['state_bytes']} | {dd['max_abs_dV_V']:.1e} | "
            f"{ff['max_abs_dV_V']:.2e} |"
        )
    cpu = ""
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    result = {
        "command": " ".join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
        "quick": args.quick,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t_start)),
        "total_wall_s": round(time.time() - t_start, 2),
        "machine": {
            "platform": platform.platform(),
            "cpu_model": cpu,
            "python": platform.python_version(),
            "cc": _run([args.cc, "--version"]).splitlines()[0],
            "loadavg_start": load_start,
            "loadavg_end": _loadavg(),
        },
        "setup": {
            "scenario": "step (0.2 -> 1.3 rad at 1 s, 2 s, 2000 samples), nonlinear plant, "
            "ADC sensor, no noise",
            "cflags": [*CFLAGS, "-O2"],
            "timing": f"median (and min) over {repeats} repeats of {passes} passes of the "
            "2000 recorded samples; ns per step call (init once per pass included)",
            "sizes": "size -A of the module object: .text = code, .rodata = parameter "
            "vector and literals; berkeley_text = size's text column (code + rodata)",
        },
        "controllers": rows,
        "markdown": "\n".join(md),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
