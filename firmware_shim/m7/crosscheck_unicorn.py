"""Independent cross-check of the qemu -icount counter with unicorn (optional tool).

Runs the same ELF that harness.py runs on qemu-system-arm, but in unicorn (PyPI) as a
Thumb-2 core (NOT UC_MODE_MCLASS, which drops the double-precision FPU), with a code
hook on every instruction. The board's TIMER0 is emulated from that exact instruction
count (value = 0xFFFFFFFF - floor(n * 25.6); the /256 dual timer likewise), semihosting (bkpt 0xab: SYS_WRITE0,
SYS_EXIT_EXTENDED) is handled here, so the program prints the same "@@bdq_count" records
from a count made by a different emulator. Equal output = the qemu counts are exact.

Usage: python -m firmware_shim.m7.crosscheck_unicorn path/to/prog.elf
Needs `pip install unicorn` (not a project dependency); slow (~1 µs per instruction).
"""

from __future__ import annotations

import struct
import sys
from dataclasses import dataclass
from pathlib import Path

FLASH = (0x00000000, 4 << 20)
RAM = (0x20000000, 4 << 20)
PERIPH = (0x40000000, 0x3000)  # TIMER0, TIMER1, dual timer
SCS = (0xE000E000, 0x1000)  # CPACR, SCB: plain memory here
TIMER_VALUE = 0x40000004
DUALTIMER1_VALUE = 0x40002004  # prescaled by 256
TICKS_PER_INSN_NUM, TICKS_PER_INSN_DEN = 128, 5  # 25.6 = 1024 ns / 40 ns


@dataclass(frozen=True)
class UnicornRun:
    exit_status: int
    output: str
    instructions: int


def _load_segments(elf: bytes) -> list[tuple[int, bytes, int]]:
    if elf[:4] != b"\x7fELF" or elf[4] != 1 or elf[5] != 1:
        raise ValueError("not a 32-bit little-endian ELF")
    (e_phoff,) = struct.unpack_from("<I", elf, 28)
    e_phentsize, e_phnum = struct.unpack_from("<HH", elf, 42)
    segs = []
    for i in range(e_phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz, p_memsz, _f, _a = struct.unpack_from(
            "<8I", elf, e_phoff + i * e_phentsize
        )
        if p_type == 1 and p_filesz:  # PT_LOAD, loaded at the physical (load) address
            segs.append((p_paddr, elf[p_offset : p_offset + p_filesz], p_memsz))
    return segs


def run(elf_path: Path, max_instructions: int = 50_000_000) -> UnicornRun:
    from unicorn import UC_ARCH_ARM, UC_HOOK_CODE, UC_HOOK_INTR, UC_MODE_THUMB, UC_PROT_ALL, Uc
    from unicorn import arm_const as A

    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    for base, size in (FLASH, RAM, SCS):
        uc.mem_map(base, size, UC_PROT_ALL)
    for addr, data, _memsz in _load_segments(elf_path.read_bytes()):
        uc.mem_write(addr, data)
    # The reset handler writes CPACR in memory (M-profile); here enable the VFP the A way.
    uc.reg_write(A.UC_ARM_REG_C1_C0_2, uc.reg_read(A.UC_ARM_REG_C1_C0_2) | (0xF << 20))
    uc.reg_write(A.UC_ARM_REG_FPEXC, 0x40000000)

    count = 0
    out: list[str] = []
    status: list[int] = []

    def on_code(_uc, _addr, _size, _ud):
        nonlocal count
        count += 1
        if count > max_instructions:
            _uc.emu_stop()

    def timer_read(_uc, offset, _size, _ud):
        # The executing load is already counted by the code hook: exclude it, as
        # qemu's icount does for the instruction that performs the I/O.
        ticks = ((count - 1) * TICKS_PER_INSN_NUM) // TICKS_PER_INSN_DEN
        if PERIPH[0] + offset == TIMER_VALUE:
            return (0xFFFFFFFF - ticks) & 0xFFFFFFFF
        if PERIPH[0] + offset == DUALTIMER1_VALUE:
            return (0xFFFFFFFF - (ticks >> 8)) & 0xFFFFFFFF
        return 0

    def timer_write(_uc, _offset, _size, _value, _ud):
        return None

    def on_intr(_uc, intno, _ud):
        pc = _uc.reg_read(A.UC_ARM_REG_PC)
        insn = bytes(_uc.mem_read(pc, 2))
        if intno != 7 or insn != b"\xab\xbe":  # EXCP_BKPT with "bkpt 0xab"
            status.append(200)
            out.append(f"\n@@unicorn unexpected exception {intno} at pc={pc:#x}\n")
            _uc.emu_stop()
            return
        op = _uc.reg_read(A.UC_ARM_REG_R0)
        arg = _uc.reg_read(A.UC_ARM_REG_R1)
        if op == 0x04:  # SYS_WRITE0
            s = bytearray()
            while True:
                b = _uc.mem_read(arg + len(s), 64)
                z = b.find(0)
                if z >= 0:
                    s += b[:z]
                    break
                s += b
            out.append(s.decode("latin-1"))
            _uc.reg_write(A.UC_ARM_REG_PC, (pc + 2) | 1)
        elif op == 0x20:  # SYS_EXIT_EXTENDED
            _reason, code = struct.unpack("<II", _uc.mem_read(arg, 8))
            status.append(code)
            _uc.emu_stop()
        else:
            status.append(201)
            out.append(f"\n@@unicorn unsupported semihosting op {op:#x}\n")
            _uc.emu_stop()

    uc.mmio_map(PERIPH[0], PERIPH[1], timer_read, None, timer_write, None)
    uc.hook_add(UC_HOOK_CODE, on_code)
    uc.hook_add(UC_HOOK_INTR, on_intr)
    sp, reset = struct.unpack("<II", bytes(uc.mem_read(0, 8)))
    uc.reg_write(A.UC_ARM_REG_SP, sp)
    uc.emu_start(reset | 1, 0xFFFFFFFF)
    if not status:
        raise RuntimeError(f"unicorn stopped without an exit after {count} instructions")
    return UnicornRun(status[0], "".join(out), count)


def main(argv: list[str]) -> int:
    r = run(Path(argv[1]))
    sys.stdout.write(r.output)
    sys.stdout.write(f"@@unicorn exit={r.exit_status} instructions={r.instructions}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
