# Hand-written minimal declaration for the host build (not a copy): the fields bdq_control writes
# of PX4 v1.16.0 msg/versioned/RegisterExtComponentRequest.msg (left out: the mode replacement
# fields, which a component without a mode leaves zero).
uint32 MESSAGE_VERSION = 0
uint64 timestamp
uint64 request_id
char[25] name
uint16 LATEST_PX4_ROS2_API_VERSION = 1
uint16 px4_ros2_api_version
bool register_arming_check
bool register_mode
bool register_mode_executor
uint8 ORB_QUEUE_LENGTH = 2
