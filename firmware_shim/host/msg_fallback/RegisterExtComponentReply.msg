# Hand-written minimal declaration for the host build (not a copy): the fields of PX4 v1.16.0
# msg/versioned/RegisterExtComponentReply.msg (commander -> the registering component).
uint32 MESSAGE_VERSION = 0
uint64 timestamp
uint64 request_id
char[25] name
uint16 px4_ros2_api_version
bool success
int8 arming_check_id
int8 mode_id
int8 mode_executor_id
uint8 ORB_QUEUE_LENGTH = 2
