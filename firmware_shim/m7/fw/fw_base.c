/*
 * fw_base.c -- fw_main.c without the controller: the difference of the two linked programs
 * is the controller plus the library code it pulls in (firmware_shim/m7/firmware.py).
 */
volatile int bdq_fw_sink;

int main(void)
{
    for (;;) {
        bdq_fw_sink = 0;
    }
}
