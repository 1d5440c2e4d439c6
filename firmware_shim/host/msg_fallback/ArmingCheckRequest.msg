# Hand-written minimal declaration for the host build (not a copy): the fields bdq_control reads
# of PX4 v1.16.0 msg/versioned/ArmingCheckRequest.msg (commander -> every registered check).
uint32 MESSAGE_VERSION = 0
uint64 timestamp
uint8 request_id
