############################################################################
# bdq_control: PX4 module around the generated bdq controller (generated/).
# The library target `bdq_generated` (the generated C) and the parameters (module.yaml, which
# codegen renders into the generated folder with the config's defaults) come from
# ../../CMakeLists.txt.
############################################################################

px4_add_module(
	MODULE modules__bdq_control
	MAIN bdq_control
	COMPILE_FLAGS
		${MAX_CUSTOM_OPT_LEVEL}
	SRCS
		BdqControl.cpp
		BdqControl.hpp
		frames.hpp
	DEPENDS
		bdq_generated
	EXTERNAL
	)
