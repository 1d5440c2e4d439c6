/*
 * fw_sizes.c -- sizeof() of the controller's structs as the cross compiler lays them out.
 * Each size is the byte size of an array symbol (read with arm-none-eabi-nm -S by
 * firmware_shim/m7/firmware.py). Compiled, never linked.
 */
#include "bdq_controller.h"

#define BDQ_FW_SIZEOF(name, type) \
    extern const unsigned char bdq_fw_sizeof_##name[sizeof(type)]; \
    const unsigned char bdq_fw_sizeof_##name[sizeof(type)] = { 0 }

BDQ_FW_SIZEOF(bdq_controller, bdq_controller);
BDQ_FW_SIZEOF(att_mpc, bdq_att_mpc);
BDQ_FW_SIZEOF(pos_mpc, bdq_pos_mpc);
BDQ_FW_SIZEOF(eso, bdq_eso);
BDQ_FW_SIZEOF(switch, bdq_switch);
BDQ_FW_SIZEOF(bdq_input, bdq_input);
BDQ_FW_SIZEOF(bdq_setpoint, bdq_setpoint);
BDQ_FW_SIZEOF(bdq_output, bdq_output);
BDQ_FW_SIZEOF(bdq_lkt, bdq_lkt);
