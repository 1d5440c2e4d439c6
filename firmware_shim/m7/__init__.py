"""Bare-metal Cortex-M7 (qemu mps2-an500) build, run and instruction-count harness."""
