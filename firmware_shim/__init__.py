"""PX4 external module (src/), host stand-ins for software-in-the-loop (host/), bare-metal Cortex-M7
cost harness (m7/)."""
