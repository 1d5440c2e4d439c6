############################################################################
# firmware_shim/src: PX4 external modules folder (EXTERNAL_MODULES_LOCATION=firmware_shim).
#
# PX4 adds this directory with add_subdirectory() and then every entry of
# config_module_list_external. Targets defined here exist before the modules are added.
#
# BDQ_GENERATED_DIR: the folder with the generated C (bdq_*.c/h, manifest.json). Default: the
# repository's generated/ (../../generated relative to this file). Point it elsewhere with
#   make px4_fmu-v6x_default EXTERNAL_MODULES_LOCATION=<repo>/firmware_shim \
#        CMAKE_ARGS="-DBDQ_GENERATED_DIR=/abs/path/to/generated"
# or, in an existing build folder: cmake -DBDQ_GENERATED_DIR=... build/px4_fmu-v6x_default
#
# BDQ_REAL_IS_FLOAT: 1 (default, PX4 flies float) or 0 (double; the M7's FPv5-D16 has a
# double FPU, at about twice the cost per operation).
############################################################################

set(BDQ_GENERATED_DIR "${CMAKE_CURRENT_LIST_DIR}/../../generated" CACHE PATH
	"folder of the generated bdq controller C sources (bdq_controller.h, bdq_*.c)")
set(BDQ_REAL_IS_FLOAT 1 CACHE STRING "bdq_real: 1 = float, 0 = double")
get_filename_component(BDQ_GENERATED_DIR_ABS "${BDQ_GENERATED_DIR}" ABSOLUTE)

if(NOT EXISTS "${BDQ_GENERATED_DIR_ABS}/bdq_controller.h")
	message(FATAL_ERROR "bdq_control: no bdq_controller.h in BDQ_GENERATED_DIR=${BDQ_GENERATED_DIR_ABS} "
		"(run `make codegen` in the bdq-control repository, or set -DBDQ_GENERATED_DIR)")
endif()

file(GLOB BDQ_GENERATED_SOURCES "${BDQ_GENERATED_DIR_ABS}/bdq_*.c")
# re-run cmake when the generated set changes (a new codegen)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${BDQ_GENERATED_DIR_ABS}/manifest.json")

if(COMMAND px4_add_library)
	px4_add_library(bdq_generated ${BDQ_GENERATED_SOURCES})
else()
	add_library(bdq_generated STATIC ${BDQ_GENERATED_SOURCES})
endif()

target_include_directories(bdq_generated PUBLIC "${BDQ_GENERATED_DIR_ABS}")
# The module's parameters BDQ_* (what px4_add_module's MODULE_CONFIG would add): codegen renders
# module.yaml into the generated folder, its defaults the config's, so they match the C built here.
if(NOT EXISTS "${BDQ_GENERATED_DIR_ABS}/module.yaml")
	message(FATAL_ERROR "bdq_control: no module.yaml in BDQ_GENERATED_DIR=${BDQ_GENERATED_DIR_ABS} (run `make codegen`)")
endif()
set_property(GLOBAL APPEND PROPERTY PX4_MODULE_CONFIG_FILES "${BDQ_GENERATED_DIR_ABS}/module.yaml")
target_compile_definitions(bdq_generated PUBLIC BDQ_REAL_IS_FLOAT=${BDQ_REAL_IS_FLOAT})
# The generated C must compute in IEEE arithmetic what the host, the simulation and the
# Cortex-M7 counts compute (bit for bit with -ffp-contract=off), and keep its isfinite() checks.
# PX4 v1.16 adds -fno-signed-zeros -fno-trapping-math -freciprocal-math to every target
# (cmake/px4_add_common_flags.cmake; -funsafe-math-optimizations itself is commented out there).
# x / y -> x * (1 / y) changes results in the last bit: undo the three here (target options come
# after PX4's global ones). -fno-finite-math-only: no flag may fold isfinite() to a constant.
target_compile_options(bdq_generated PRIVATE -fno-reciprocal-math -fsigned-zeros -ftrapping-math
	-fno-finite-math-only -ffp-contract=off -O2)

set(config_module_list_external
	modules/bdq_control
	PARENT_SCOPE
	)
