# Mode request for bdq_control (edge-triggered in the controller: a change of mode_request
# to the other mode starts a commanded 180 degree flip). Published by `bdq_control mode ...`.

uint64 timestamp                # time since system start (microseconds)

int8 REQUEST_NONE = -1
int8 REQUEST_NORMAL = 0
int8 REQUEST_REVERSED = 1
int8 mode_request

float32[2] flip_axis            # body xy axis (FRD) to rotate about in a commanded flip, e.g. (1, 0): roll
