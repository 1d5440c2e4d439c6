"""Host build of the PX4 module bdq_control, unchanged, against the stand-ins in host/include.

    from firmware_shim.host.build import build_host_module
    lib = build_host_module()            # Path of libbdq_sitl.so (bdq_real = float, as PX4 flies)
    lib = build_host_module("double")    # the same module over generated/ built with bdq_real = double

What it builds (under /work/main/build/host/<precision>-<key>/, reused while nothing changed):
  * gen/: the host uORB topic headers (uORB/topics/*.h, PX4 field names and types), the topic
    metadata, the typed SITL functions bdq_sitl_publish_<topic>/bdq_sitl_read_<topic>, the
    parameter table generated from module.yaml (px4_parameters_host.hpp), and cdef.h, the
    same structs for cffi;
  * src/modules/bdq_control/BdqControl.cpp with g++ -std=c++17 -Wall -Wextra -Werror
    -Wdouble-promotion -Wshadow -Wfloat-equal -fno-exceptions -fno-rtti;
  * generated/bdq_*.c with gcc -std=c99 -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion
    -Wshadow -Wfloat-equal, -DBDQ_REAL_IS_FLOAT=0|1;
  * one shared library (-Wl,--no-undefined) with the C ABI of host/src/bdq_sitl.cpp.

The cache key hashes every input file, the flags and the compiler versions. The topic field
lists below follow PX4's msg/ definitions (v1.16, msg/versioned/ for the versioned ones); the
module's own messages come from firmware_shim/msg/*.msg.
"""
from __future__ import annotations

import concurrent.futures
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

HOST_DIR = Path(__file__).resolve().parent
SHIM_DIR = HOST_DIR.parent
REPO_ROOT = SHIM_DIR.parent
GENERATED_DIR = REPO_ROOT / "generated"
MODULE_DIR = SHIM_DIR / "src" / "modules" / "bdq_control"
MSG_DIR = SHIM_DIR / "msg"
BUILD_ROOT = REPO_ROOT / "build" / "host"
LIB_NAME = "libbdq_sitl.so"
CACHE_KEEP = 6

CXX = os.environ.get("CXX", "g++")
CC = os.environ.get("CC", "gcc")
CXX_STRICT = ["-std=c++17", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion", "-Wshadow", "-Wfloat-equal",
              "-fno-exceptions", "-fno-rtti"]
CXXFLAGS = CXX_STRICT + ["-O2", "-ffp-contract=off", "-fPIC", "-fvisibility=hidden"]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wdouble-promotion", "-Wshadow",
          "-Wfloat-equal", "-O2", "-ffp-contract=off", "-fPIC"]
LDFLAGS = ["-shared", "-Wl,--no-undefined"]
PRECISIONS = {"float": 1, "double": 0}


class HostBuildError(RuntimeError):
    """The host build failed; the message carries the compiler's output."""


# ------------------------------------------------------------------------------ topics
@dataclass(frozen=True)
class Field:
    type: str     # msg type: uint64, float32, bool, ... or a nested message (CamelCase)
    name: str
    count: int = 0  # 0: scalar, N: array of N


@dataclass(frozen=True)
class Const:
    type: str
    name: str
    value: str


@dataclass(frozen=True)
class Message:
    name: str        # snake_case: the topic / header name
    fields: tuple
    consts: tuple = ()
    topic: bool = True  # False: only nested in other messages


def _f(spec: str) -> tuple:
    """'uint64 timestamp; float32[3] xyz' -> Fields."""
    out = []
    for part in spec.split(";"):
        part = part.strip()
        if not part:
            continue
        t, n = part.split()
        m = re.fullmatch(r"(\w+)\[(\d+)\]", t)
        out.append(Field(m.group(1), n, int(m.group(2))) if m else Field(t, n))
    return tuple(out)


def _c(spec: str) -> tuple:
    out = []
    for part in spec.split(";"):
        part = part.strip()
        if part:
            lhs, v = part.split("=")
            t, n = lhs.split()
            out.append(Const(t, n, v.strip()))
    return tuple(out)


# PX4 topics the module uses (field names and types as PX4 v1.16's msg/ files).
PX4_MESSAGES = (
    Message("vehicle_angular_velocity", _f("uint64 timestamp; uint64 timestamp_sample; float32[3] xyz; "
                                           "float32[3] xyz_derivative"), _c("uint32 MESSAGE_VERSION = 0")),
    Message("vehicle_attitude", _f("uint64 timestamp; uint64 timestamp_sample; float32[4] q; "
                                   "float32[4] delta_q_reset; uint8 quat_reset_counter"),
            _c("uint32 MESSAGE_VERSION = 0")),
    Message("vehicle_local_position", _f(
        "uint64 timestamp; uint64 timestamp_sample; bool xy_valid; bool z_valid; bool v_xy_valid; bool v_z_valid; "
        "float32 x; float32 y; float32 z; float32[2] delta_xy; uint8 xy_reset_counter; float32 delta_z; "
        "uint8 z_reset_counter; float32 vx; float32 vy; float32 vz; float32 z_deriv; float32[2] delta_vxy; "
        "uint8 vxy_reset_counter; float32 delta_vz; uint8 vz_reset_counter; float32 ax; float32 ay; float32 az; "
        "float32 heading; float32 heading_var; float32 unaided_heading; float32 delta_heading; "
        "uint8 heading_reset_counter; bool heading_good_for_control; float32 tilt_var; bool xy_global; "
        "bool z_global; uint64 ref_timestamp; float64 ref_lat; float64 ref_lon; float32 ref_alt; "
        "bool dist_bottom_valid; float32 dist_bottom; float32 dist_bottom_var; float32 delta_dist_bottom; "
        "uint8 dist_bottom_reset_counter; uint8 dist_bottom_sensor_bitfield; float32 eph; float32 epv; "
        "float32 evh; float32 evv; bool dead_reckoning; float32 vxy_max; float32 vz_max; float32 hagl_min; "
        "float32 hagl_max_z; float32 hagl_max_xy"),
        _c("uint32 MESSAGE_VERSION = 1; uint8 DIST_BOTTOM_SENSOR_NONE = 0; uint8 DIST_BOTTOM_SENSOR_RANGE = 1; "
           "uint8 DIST_BOTTOM_SENSOR_FLOW = 2")),
    Message("trajectory_setpoint", _f("uint64 timestamp; float32[3] position; float32[3] velocity; "
                                      "float32[3] acceleration; float32[3] jerk; float32 yaw; float32 yawspeed"),
            _c("uint32 MESSAGE_VERSION = 0")),
    Message("esc_report", _f(
        "uint64 timestamp; uint32 esc_errorcount; int32 esc_rpm; float32 esc_voltage; float32 esc_current; "
        "float32 esc_temperature; float32 motor_temperature; uint8 esc_address; uint8 esc_cmdcount; "
        "uint8 esc_state; uint8 actuator_function; uint16 failures; int8 esc_power"),
        _c("uint8 ACTUATOR_FUNCTION_MOTOR1 = 101; uint8 ACTUATOR_FUNCTION_MOTOR2 = 102; "
           "uint8 ACTUATOR_FUNCTION_MOTOR3 = 103; uint8 ACTUATOR_FUNCTION_MOTOR4 = 104"), topic=False),
    Message("esc_status", _f(
        "uint64 timestamp; uint16 counter; uint16 motor_temperature_counter; uint8 esc_count; "
        "uint8 esc_connectiontype; uint8 esc_online_flags; uint8 esc_armed_flags; EscReport[8] esc"),
        _c("uint8 CONNECTED_ESC_MAX = 8; uint8 ESC_CONNECTION_TYPE_PPM = 0; uint8 ESC_CONNECTION_TYPE_SERIAL = 1; "
           "uint8 ESC_CONNECTION_TYPE_ONESHOT = 2; uint8 ESC_CONNECTION_TYPE_I2C = 3; "
           "uint8 ESC_CONNECTION_TYPE_CAN = 4; uint8 ESC_CONNECTION_TYPE_DSHOT = 5")),
    Message("actuator_armed", _f("uint64 timestamp; bool armed; bool prearmed; bool ready_to_arm; bool lockdown; "
                                 "bool manual_lockdown; bool force_failsafe; bool in_esc_calibration_mode")),
    Message("actuator_motors", _f("uint64 timestamp; uint64 timestamp_sample; uint16 reversible_flags; "
                                  "float32[12] control"),
            _c("uint32 MESSAGE_VERSION = 0; uint8 ACTUATOR_FUNCTION_MOTOR1 = 101; uint8 NUM_CONTROLS = 12")),
    Message("parameter_update", _f("uint64 timestamp; uint32 instance; uint32 get_count; uint32 set_count; "
                                   "uint32 find_count; uint32 export_count; uint16 active; uint16 changed; "
                                   "uint16 custom_default")),
)

_CTYPES = {"uint64": "uint64_t", "int64": "int64_t", "uint32": "uint32_t", "int32": "int32_t",
           "uint16": "uint16_t", "int16": "int16_t", "uint8": "uint8_t", "int8": "int8_t", "bool": "bool",
           "float32": "float", "float64": "double", "char": "char"}


def snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def parse_msg(path: Path) -> Message:
    """A PX4 .msg file (fields, constants, comments) -> Message."""
    fields, consts = [], []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            lhs, v = line.split("=", 1)
            t, n = lhs.split()
            consts.append(Const(t, n, v.strip()))
            continue
        t, n = line.split()
        m = re.fullmatch(r"(\w+)\[(\d+)\]", t)
        fields.append(Field(m.group(1), n, int(m.group(2))) if m else Field(t, n))
    if not fields or fields[0] != Field("uint64", "timestamp"):
        raise HostBuildError(f"{path}: the first field must be 'uint64 timestamp'")
    return Message(snake(path.stem), tuple(fields), tuple(consts))


def messages() -> tuple:
    own = tuple(parse_msg(p) for p in sorted(MSG_DIR.glob("*.msg")))
    return PX4_MESSAGES + own


def _ctype(t: str) -> str:
    return _CTYPES.get(t) or f"{snake(t)}_s"


def _field_decl(f: Field) -> str:
    return f"{_ctype(f.type)} {f.name}{f'[{f.count}]' if f.count else ''};"


def _topic_header(m: Message) -> str:
    nested = sorted({snake(f.type) for f in m.fields if f.type not in _CTYPES})
    inc = "".join(f"#include <uORB/topics/{n}.h>\n" for n in nested)
    body = "".join(f"\t{_field_decl(f)}\n" for f in m.fields)
    consts = "".join(f"\tstatic constexpr {_ctype(c.type)} {c.name} = {c.value};\n" for c in m.consts)
    decl = f"ORB_DECLARE({m.name});\n" if m.topic else ""
    return (f"/* Generated by firmware_shim/host/build.py: host stand-in of PX4's uORB/topics/{m.name}.h */\n"
            f"#pragma once\n\n#include <cstdint>\n#include <uORB/uORB.h>\n{inc}\n"
            f"struct {m.name}_s {{\n{body}{consts}}};\n\n{decl}")


def _cdef(msgs) -> str:
    out = []
    for m in msgs:
        body = "".join(f"    {_field_decl(f)}\n" for f in m.fields)
        out.append(f"typedef struct {{\n{body}}} {m.name}_s;\n")
        if m.topic:
            out.append(f"int bdq_sitl_publish_{m.name}(const {m.name}_s *msg);\n"
                       f"int bdq_sitl_read_{m.name}({m.name}_s *out, uint32_t *generation);\n"
                       f"uint32_t bdq_sitl_sizeof_{m.name}(void);\n")
    return "".join(out)


SITL_CDEF = """
int bdq_sitl_create(void);
int bdq_sitl_start(void);
int bdq_sitl_stop(void);
int bdq_sitl_command(int argc, const char *const *argv);
void bdq_sitl_set_time_us(uint64_t t);
uint64_t bdq_sitl_time_us(void);
int bdq_sitl_run(void);
int bdq_sitl_param_set_float(const char *name, float value);
int bdq_sitl_param_set_int(const char *name, int32_t value);
int bdq_sitl_param_get_float(const char *name, float *value);
int bdq_sitl_param_get_int(const char *name, int32_t *value);
int bdq_sitl_real_is_float(void);
uint32_t bdq_sitl_controller_size(void);
double bdq_sitl_max_speed_rad_s(void);
"""


def _topics_sources(msgs) -> tuple[str, str]:
    inc = "".join(f"#include <uORB/topics/{m.name}.h>\n" for m in msgs)
    meta = "".join(f'extern "C" const struct orb_metadata __orb_{m.name} = {{"{m.name}", sizeof({m.name}_s), '
                   f'sizeof({m.name}_s), {i}}};\n' for i, m in enumerate(x for x in msgs if x.topic))
    topics = "/* Generated by firmware_shim/host/build.py: host topic metadata */\n" + inc + "\n" + meta
    fns = []
    for m in msgs:
        if not m.topic:
            continue
        fns.append(
            f'extern "C" __EXPORT int bdq_sitl_publish_{m.name}(const {m.name}_s *msg)\n'
            f"{{\n\treturn px4_host_publish(ORB_ID({m.name}), msg) ? 0 : -1;\n}}\n\n"
            f'extern "C" __EXPORT int bdq_sitl_read_{m.name}({m.name}_s *out, uint32_t *generation)\n'
            f"{{\n\tunsigned g = 0;\n\tconst bool ok = px4_host_read(ORB_ID({m.name}), out, &g);\n\n"
            f"\tif (generation) {{ *generation = g; }}\n\n\treturn ok ? 0 : -1;\n}}\n\n"
            f'extern "C" __EXPORT uint32_t bdq_sitl_sizeof_{m.name}(void)\n'
            f"{{\n\treturn static_cast<uint32_t>(sizeof({m.name}_s));\n}}\n\n")
    sitl = ("/* Generated by firmware_shim/host/build.py: typed SITL topic functions */\n"
            "#include <px4_platform_common/defines.h>\n#include \"px4_host.hpp\"\n" + inc + "\n" + "".join(fns))
    return topics, sitl


# ------------------------------------------------------------------------------ module.yaml
class _MiniYaml:
    """The YAML subset module.yaml uses (block mappings, '- ' lists of mappings, '|' block
    scalars, plain scalars). The project has no YAML dependency; tests cross-check with PyYAML
    where it is installed."""

    def __init__(self, text: str):
        self.lines = text.splitlines()
        self.i = 0

    @staticmethod
    def _indent(line: str) -> int:
        return len(line) - len(line.lstrip(" "))

    def _skip(self) -> None:
        while self.i < len(self.lines) and (not self.lines[self.i].strip()
                                            or self.lines[self.i].strip().startswith("#")):
            self.i += 1

    @staticmethod
    def _scalar(s: str):
        s = s.strip()
        if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
            return s[1:-1]
        if s in ("true", "True"):
            return True
        if s in ("false", "False"):
            return False
        for conv in (int, float):
            try:
                return conv(s)
            except ValueError:
                pass
        return s

    def load(self):
        self._skip()
        return self._map(self._indent(self.lines[self.i])) if self.i < len(self.lines) else None

    def _map(self, ind: int) -> dict:
        d = {}
        while True:
            self._skip()
            if self.i >= len(self.lines):
                return d
            line = self.lines[self.i]
            cur, content = self._indent(line), line.strip()
            if cur < ind or content.startswith("- "):
                return d
            if cur > ind:
                raise HostBuildError(f"module.yaml line {self.i + 1}: unexpected indentation")
            key, sep, rest = content.partition(":")
            if not sep:
                raise HostBuildError(f"module.yaml line {self.i + 1}: expected 'key: value'")
            key, rest = key.strip(), rest.strip()
            self.i += 1
            if rest == "|":
                d[key] = self._block(ind)
            elif rest == "":
                self._skip()
                if self.i >= len(self.lines):
                    d[key] = None
                    continue
                nxt = self.lines[self.i]
                ni = self._indent(nxt)
                if nxt.strip().startswith("- ") and ni >= ind:
                    d[key] = self._list(ni)
                elif ni > ind:
                    d[key] = self._map(ni)
                else:
                    d[key] = None
            else:
                d[key] = self._scalar(rest)

    def _list(self, ind: int) -> list:
        items = []
        while True:
            self._skip()
            if self.i >= len(self.lines):
                return items
            line = self.lines[self.i]
            if self._indent(line) != ind or not line.strip().startswith("- "):
                return items
            self.lines[self.i] = " " * (ind + 2) + line.strip()[2:]
            items.append(self._map(ind + 2))

    def _block(self, ind: int) -> str:
        out, block_ind = [], None
        while self.i < len(self.lines):
            line = self.lines[self.i]
            if line.strip() and self._indent(line) <= ind:
                break
            if line.strip():
                block_ind = self._indent(line) if block_ind is None else block_ind
                out.append(line[block_ind:])
            else:
                out.append("")
            self.i += 1
        while out and not out[-1]:
            out.pop()
        return "\n".join(out) + "\n"


def load_module_yaml(path: Path = MODULE_DIR / "module.yaml") -> dict:
    return _MiniYaml(path.read_text()).load()


@dataclass(frozen=True)
class ParamDef:
    name: str
    type: str        # module.yaml type: float, int32, boolean, enum, bitmask
    default: float | int
    min: float | None = None
    max: float | None = None
    unit: str | None = None

    @property
    def is_float(self) -> bool:
        return self.type == "float"


def module_params(path: Path = MODULE_DIR / "module.yaml") -> tuple:
    doc = load_module_yaml(path)
    out = []
    for group in doc.get("parameters", []):
        for name, d in group["definitions"].items():
            out.append(ParamDef(name, d["type"], d["default"], d.get("min"), d.get("max"), d.get("unit")))
    return tuple(out)


def _params_sources(params) -> tuple[str, str]:
    enum = "".join(f"\t{p.name} = {i},\n" for i, p in enumerate(params))
    hdr = ("/* Generated by firmware_shim/host/build.py from module.yaml (PX4 generates px4_parameters.hpp) */\n"
           "#pragma once\n\n#include <cstdint>\n\nnamespace px4\n{\nenum class params : int16_t {\n" + enum +
           "};\n} // namespace px4\n\nstruct px4_host_param_def {\n\tconst char *name;\n\tuint8_t type;"
           " // 0 int32, 1 float\n\tint32_t default_int;\n\tfloat default_float;\n};\n\n"
           f"static constexpr int PX4_HOST_PARAM_COUNT = {len(params)};\n"
           "extern const px4_host_param_def px4_host_param_defs[PX4_HOST_PARAM_COUNT];\n")
    rows = []
    for p in params:
        if p.is_float:
            rows.append(f'\t{{"{p.name}", 1, 0, {float(p.default)!r}f}},\n')
        else:
            rows.append(f'\t{{"{p.name}", 0, {int(p.default)}, 0.0f}},\n')
    src = ("/* Generated by firmware_shim/host/build.py from module.yaml */\n#include \"px4_parameters_host.hpp\"\n\n"
           "const px4_host_param_def px4_host_param_defs[PX4_HOST_PARAM_COUNT] = {\n" + "".join(rows) + "};\n")
    return hdr, src


# ------------------------------------------------------------------------------ build
def _inputs(generated: Path) -> list[Path]:
    files = [Path(__file__).resolve()]
    for root in (MODULE_DIR, MSG_DIR, HOST_DIR / "include", HOST_DIR / "src"):
        files += sorted(p for p in root.rglob("*") if p.is_file())
    files += sorted(generated.glob("bdq_*.[ch]"))
    return files


def _tool_version(tool: str) -> str:
    try:
        return subprocess.run([tool, "--version"], check=True, capture_output=True, text=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError) as e:
        raise HostBuildError(f"compiler {tool!r} not usable: {e}") from None


def _key(precision: str, generated: Path) -> str:
    h = hashlib.sha256()
    h.update(repr((precision, CXXFLAGS, CFLAGS, LDFLAGS, _tool_version(CXX), _tool_version(CC))).encode())
    for p in _inputs(generated):
        h.update(str(p).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _run(cmd: list[str]) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise HostBuildError(f"command failed ({r.returncode}): {' '.join(cmd)}\n{r.stdout}{r.stderr}")


def _write_generated(gen: Path) -> None:
    msgs = messages()
    (gen / "include" / "uORB" / "topics").mkdir(parents=True, exist_ok=True)
    (gen / "src").mkdir(parents=True, exist_ok=True)
    for m in msgs:
        (gen / "include" / "uORB" / "topics" / f"{m.name}.h").write_text(_topic_header(m))
    topics, sitl = _topics_sources(msgs)
    (gen / "src" / "uorb_topics.cpp").write_text(topics)
    (gen / "src" / "sitl_topics.cpp").write_text(sitl)
    hdr, src = _params_sources(module_params())
    (gen / "include" / "px4_parameters_host.hpp").write_text(hdr)
    (gen / "src" / "params_host.cpp").write_text(src)
    (gen / "cdef.h").write_text(_cdef(msgs) + SITL_CDEF)


def _prune(root: Path, precision: str, keep: Path) -> None:
    olds = sorted((p for p in root.glob(f"{precision}-*") if p.is_dir() and p != keep),
                  key=lambda p: p.stat().st_mtime, reverse=True)
    for p in olds[CACHE_KEEP - 1:]:
        shutil.rmtree(p, ignore_errors=True)


def build_host_module(precision: str = "float", *, generated_dir: Path | None = None,
                      build_root: Path | None = None) -> Path:
    """Build (or reuse) the host shared library of bdq_control; returns its path.

    precision: "float" (bdq_real = float, as PX4 flies) or "double" (for comparisons with the
    double cffi build of the same generated C). Raises HostBuildError with the compiler output."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, not {precision!r}")
    generated = (generated_dir or GENERATED_DIR).resolve()
    if not (generated / "bdq_controller.h").is_file():
        raise HostBuildError(f"no bdq_controller.h in {generated}: run `make codegen`")
    root = (build_root or BUILD_ROOT).resolve()
    out_dir = root / f"{precision}-{_key(precision, generated)}"
    lib = out_dir / LIB_NAME
    if lib.is_file() and (out_dir / "gen" / "cdef.h").is_file():
        return lib

    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{precision}-", dir=root))
    try:
        gen = tmp / "gen"
        _write_generated(gen)
        is_float = PRECISIONS[precision]
        defs = [f"-DBDQ_REAL_IS_FLOAT={is_float}"]
        cxx_inc = ["-I", str(HOST_DIR / "include"), "-I", str(gen / "include"), "-I", str(HOST_DIR / "src"),
                   "-I", str(MODULE_DIR), "-I", str(generated)]
        jobs = []
        for src in (MODULE_DIR / "BdqControl.cpp", HOST_DIR / "src" / "px4_host.cpp",
                    HOST_DIR / "src" / "bdq_sitl.cpp", gen / "src" / "uorb_topics.cpp",
                    gen / "src" / "sitl_topics.cpp", gen / "src" / "params_host.cpp"):
            obj = tmp / f"{src.stem}.o"
            jobs.append((obj, [CXX, *CXXFLAGS, *defs, '-DMODULE_NAME="bdq_control"', *cxx_inc, "-c", str(src),
                               "-o", str(obj)]))
        for src in sorted(generated.glob("bdq_*.c")):
            obj = tmp / f"gen_{src.stem}.o"
            jobs.append((obj, [CC, *CFLAGS, *defs, "-I", str(generated), "-c", str(src), "-o", str(obj)]))
        with concurrent.futures.ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as ex:
            for f in [ex.submit(_run, cmd) for _, cmd in jobs]:
                f.result()
        _run([CXX, *LDFLAGS, "-o", str(tmp / LIB_NAME), *(str(o) for o, _ in jobs), "-lm", "-lpthread"])
        if out_dir.exists():
            shutil.rmtree(out_dir, ignore_errors=True)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _prune(root, precision, out_dir)
    return lib


if __name__ == "__main__":  # python -m firmware_shim.host.build [float|double]
    import sys
    for p in sys.argv[1:] or ["float", "double"]:
        print(build_host_module(p))
