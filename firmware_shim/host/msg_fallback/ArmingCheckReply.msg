# Hand-written minimal declaration for the host build (not a copy): the fields bdq_control writes
# of PX4 v1.16.0 msg/versioned/ArmingCheckReply.msg (left out: Event[5] events and the mode
# requirements a generic check does not set; PX4's struct is larger and laid out differently).
uint32 MESSAGE_VERSION = 0
uint64 timestamp
uint8 request_id
uint8 registration_id
uint8 HEALTH_COMPONENT_INDEX_NONE = 0
uint8 health_component_index
bool health_component_is_present
bool health_component_warning
bool health_component_error
bool can_arm_and_run
uint8 num_events
bool mode_req_angular_velocity
bool mode_req_attitude
bool mode_req_local_alt
bool mode_req_local_position
uint8 ORB_QUEUE_LENGTH = 4
