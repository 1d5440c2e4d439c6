"""Host build of the PX4 module bdq_control and its Python driver (see firmware_shim/README.md)."""
