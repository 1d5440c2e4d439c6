# Out-of-tree uORB messages of bdq_control (PX4 reads this file when
# EXTERNAL_MODULES_LOCATION points at firmware_shim/; see firmware_shim/README.md).
set(config_msg_list_external
	BdqStatus.msg
	BdqCommand.msg
	PARENT_SCOPE
	)
