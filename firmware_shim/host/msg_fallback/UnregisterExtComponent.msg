# Hand-written minimal declaration for the host build (not a copy): the fields of PX4 v1.16.0
# msg/versioned/UnregisterExtComponent.msg (a component leaving: bdq_control stop).
uint32 MESSAGE_VERSION = 0
uint64 timestamp
char[25] name
int8 arming_check_id
int8 mode_id
int8 mode_executor_id
