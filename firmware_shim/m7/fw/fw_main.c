/*
 * fw_main.c -- the smallest program that uses the controller the way the PX4 module does
 * (params.position_external = 1: the position tick is called separately, every
 * BDQ_POS_EVERY_N_TICKS ticks, before that tick's step). It is linked, never run: the
 * linked ELF gives the controller's code and data after --gc-sections
 * (firmware_shim/m7/firmware.py). fw_base.c is the same program without the controller.
 */
#include <stdint.h>

#include "bdq_controller.h"

static bdq_controller c; /* the caller's RAM: sizeof(bdq_controller) */
static bdq_input in;
static bdq_setpoint sp;
static bdq_output out;
volatile int bdq_fw_sink;

int main(void)
{
    if (bdq_controller_init(&c) != BDQ_OK) {
        return 1;
    }
    c.params.position_external = 1;
    for (;;) {
        if (c.tick % (uint32_t)BDQ_POS_EVERY_N_TICKS == 0u) {
            bdq_fw_sink = (int)bdq_controller_position_update(&c, &in);
        }
        bdq_fw_sink = (int)bdq_controller_step(&c, &in, &sp, &out);
    }
}
