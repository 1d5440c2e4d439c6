"""Instruction counts of the controller on the emulated Cortex-M7, tick by tick.

    python -m firmware_shim.build wcet       # out/wcet.json (and out/latency.json)
    python -m firmware_shim.build fixtures   # firmware_shim/m7/fixtures/ (tests/test_wcet.py)

1. Record: ``bdq sim SCENARIO --record-inputs`` for hover, flip, impact from 1 m and from
   2 m (the compliant flip). The inputs.npz are cached under build/wcet/inputs/, keyed by
   the hash of everything the closed loop depends on (generated/, the cffi builds, sim/,
   codegen/, configs/).
2. Replay: the recorded inputs are embedded as C arrays (replay/bdq_replay.h) and run through
   replay/replay_driver.c the way the PX4 module runs the controller: position_external = 1,
   bdq_controller_position_update every BDQ_POS_EVERY_N_TICKS ticks before that tick's step.
   It runs bare-metal on ``qemu-system-arm -M mps2-an500`` with the exact instruction counter
   of harness.py; the BDQ_PROBE_BEGIN/END macros of generated/bdq_common.h are wired to the
   counter (bdq_probe.h, force-included), so each tick gives the whole step ("tick") and its
   components (ESO, LKT, attitude MPC, allocation); the position tick ("pos_mpc") is the
   driver's own count of its bdq_controller_position_update call.
   The whole recordings are replayed from t = 0 (every recorded tick is counted, so the worst
   tick is the worst recorded one); the windows around the events are reported separately.
3. Check: the same driver built for the host must print the same outputs bit for bit.
   * "identity" builds (replay/bdq_replay_libm.c linked on both sides, the only difference
     being the libm: atan2 and sin/cos): every output of every tick bit-identical, float and
     double (-ffp-contract=off on both sides);
   * the counted builds link newlib's libm (what PX4 links) and the host glibc's: they are
     compared too and the deviation is reported (atan2f/atan2 differ in the last bit on some
     arguments, and the closed loop carries such a difference on).
4. Report: out/wcet.json, per precision and component: median and max instructions per tick
   (the raw counts are the figure; microseconds at 480 MHz use a stated cycles-per-instruction
   assumption), the worst ticks and what happened there, the windows; the counts with PX4's
   global flags (-funsafe-math-optimizations ...); the measured stack high-water marks next to
   the static bound of the same build; a function profile (-Wl,--wrap wrappers around the
   functions called across translation units: condensing, QP solvers, model kernels).

Every build of one measurement compiles a private snapshot of generated/ (snapshot_generated):
others may run codegen meanwhile.

The probes' own cost is removed: ``cal <in> <pair>`` (replay_driver.c) is what a stored
probe count includes beyond the probed code and what one probe pair adds to an enclosing
count; a probe count is reduced by ``in`` (and by ``pair`` for each probe nested in it) and
the step's count by ``pair`` for each probe that ran in it.

The three steps live in wcet_record.py (recordings), wcet_replay.py (builds and replays) and
wcet_analysis.py (statistics, comparison, the full run, fixtures); this module is their one import
point (``from firmware_shim.m7 import wcet``).
"""

from firmware_shim.m7.wcet_analysis import (  # noqa: F401 (re-exported)
    CLOCK_MHZ,
    CYCLES_PER_INSTRUCTION,
    FIXTURE_AFTER,
    FIXTURE_MAX_BYTES,
    TICK_BUDGET,
    ReplayMismatch,
    _define,
    _dt,
    _num,
    _ordered_bits,
    analyse,
    assert_identical,
    compare,
    component_stats,
    describe_tick,
    events,
    fixture_prefixes,
    load_fixture,
    make_fixtures,
    profile_breakdown,
    run_wcet,
    solver_iterations,
    summary,
    us,
)
from firmware_shim.m7.wcet_record import (  # noqa: F401 (re-exported)
    BUILD_DIR,
    COL_OMEGA,
    DEFAULT_OUT,
    DRIVER,
    FIXTURE,
    FIXTURE_DIR,
    GENERATED,
    INPUT_KEYS,
    N_COLS,
    PROBE_HEADER,
    PROFILE_RT,
    REPLAY_DIR,
    REPO_ROOT,
    SCENARIO_BY_NAME,
    SCENARIOS,
    SHARED_LIBM,
    SHIM_DIR,
    Scenario,
    Segment,
    WcetError,
    _bdq_cli,
    _tree_hash,
    full_segments,
    load_rows,
    record,
    recording_key,
    rows_from_inputs,
)
from firmware_shim.m7.wcet_replay import (  # noqa: F401 (re-exported)
    _O_COLS,
    _WRAPPER,
    COMPONENTS,
    COUNTED,
    IDENTITY,
    N_SLOTS,
    PROBE_IDS,
    PROFILE_TREE,
    PX4,
    PX4_FLAGS,
    TICK_PROBE,
    Y_NAMES,
    Replay,
    Variant,
    _c_double,
    _data_cache,
    _data_file,
    _data_lock,
    _wrappers_file,
    correct_counts,
    generated_at,
    linked_libm_members,
    parse_replay,
    profile_variant,
    replay_args,
    replay_data_source,
    run_replay,
    snapshot_generated,
    static_stack,
)
