"""Where our solve's instructions go on the emulated Cortex-M7 (bench/csrc/m7_profile.c).

Per QP of a closed-loop window (warm-started as the controller does): the whole solve, and
separately one Cholesky of its final free block from scratch, one substitution, one gradient and
the input checks. With ``it`` iterations and a first-changed-index refactorisation, a solve costs
about  chk + it * (refactor + rhs + subst + grad + W update);  the split tells whether the
refactorisation is what dominates.
"""

from __future__ import annotations

import numpy as np

from .m7 import M7_EXTRA, _stage_data
from .peers import CACHE, CSRC, _lock
from .qpdata import QPSet
from .variants import Variant


def profile_m7(v: Variant, problem: str, sub: QPSet, extra: dict, idx: np.ndarray, precision: str = "double") -> dict:
    from firmware_shim.m7.harness import run_counted

    starts = np.r_[True, np.diff(idx) != 1]
    reset = (extra["reset"][idx].astype(bool) | starts).astype(np.int32)
    slot = f"slot-{problem}"
    with _lock(f"m7-{slot}"):
        data, sp = _stage_data(sub, reset, extra["z_init"][0], True, slot)
        r = run_counted(
            [],
            include_dirs=[v.gen_dir],
            driver_c=CSRC / "m7_profile.c",
            cflags_extra=M7_EXTRA,
            precision=precision,
            defines={
                "BQ_DATA": f'"{data}"',
                "BQ_SIDE": f'"{sp}"',
                ("BQ_ATT" if problem == "attitude" else "BQ_POS"): 1,
                "BDQ_REAL_IS_FLOAT": int(precision == "float"),
            },
            timeout_s=900,
            build_root=CACHE / "m7build",
        )
    c = {k: np.array(r.counts[k], dtype=float) for k in ("tot", "it1", "fac", "bs", "grad", "chk")}
    rows = np.array([[int(x) for x in ln.split()[1:]] for ln in r.lines if ln.startswith("p ")])
    it, nf = rows[:, 1], rows[:, 2]
    one = it == 1
    multi = it >= 2
    out = {
        "K": int(sub.K),
        "precision": precision,
        "n": int(sub.n),
        "median": {k: float(np.median(x)) for k, x in c.items()},
        "iterations": {"median": float(np.median(it)), "max": int(it.max()), "share_1": float(np.mean(one))},
        "free_median": float(np.median(nf)),
    }
    if one.any():
        t1 = c["tot"][one]
        out["one_iteration"] = {
            "K": int(one.sum()),
            "tot_median": float(np.median(t1)),
            "fac_share": float(np.median(c["fac"][one] / t1)),
            "subst_grad_share": float(np.median((c["bs"][one] + c["grad"][one]) / t1)),
            "checks_share": float(np.median(c["chk"][one] / t1)),
        }
    if multi.any():
        # cost of the iterations after the first (tot - it1) per iteration, against a Cholesky of
        # the final free block from scratch: equal means every iteration refactorises (almost) all
        tm = c["tot"][multi]
        per = (tm - c["it1"][multi]) / (it[multi] - 1)
        out["multi_iteration"] = {
            "K": int(multi.sum()),
            "tot_median": float(np.median(tm)),
            "tot_max": float(tm.max()),
            "it_median": float(np.median(it[multi])),
            "first_iteration_median": float(np.median(c["it1"][multi])),
            "per_extra_iteration_median": float(np.median(per)),
            "fac_median": float(np.median(c["fac"][multi])),
            "per_extra_over_fac_median": float(np.median(per / np.maximum(c["fac"][multi], 1.0))),
        }
    out["max"] = {k: float(np.max(x)) for k, x in c.items()}
    worst = int(np.argmax(c["tot"]))
    out["worst"] = {
        "k": worst,
        "tot": float(c["tot"][worst]),
        "iterations": int(it[worst]),
        "fac_final": float(c["fac"][worst]),
        "nf_final": int(nf[worst]),
    }
    o1 = out.get("one_iteration")
    out["summary"] = (
        f"median solve {out['median']['tot']:.0f} instr; Cholesky of the free block "
        f"{out['median']['fac']:.0f} ({(o1 or {}).get('fac_share', float('nan')) * 100:.0f} % of a "
        f"1-iteration solve), checks {out['median']['chk']:.0f}; worst {out['worst']['tot']:.0f} at "
        f"{out['worst']['iterations']} iterations"
    )
    return out
