# Fallback definitions of common ROS 2 infrastructure types, used only when a log carries no
# usable definition for them (from rcl_interfaces, Apache-2.0). Concatenated definition format.
================================================================================
MSG: rcl_interfaces/Log
builtin_interfaces/Time stamp
uint8 level
string name
string msg
string file
string function
uint32 line
================================================================================
MSG: rcl_interfaces/ParameterEvent
builtin_interfaces/Time stamp
string node
Parameter[] new_parameters
Parameter[] changed_parameters
Parameter[] deleted_parameters
================================================================================
MSG: rcl_interfaces/Parameter
string name
ParameterValue value
================================================================================
MSG: rcl_interfaces/ParameterValue
uint8 type
bool bool_value
int64 integer_value
float64 double_value
string string_value
byte[] byte_array_value
bool[] bool_array_value
int64[] integer_array_value
float64[] double_array_value
string[] string_array_value
================================================================================
MSG: std_msgs/String
string data
================================================================================
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
================================================================================
MSG: service_msgs/ServiceEventInfo
# The header of a service event (service_msgs, ROS 2 Iron to Kilted: a client_gid of 16
# bytes; later releases' UUID client_id has the same 16 bytes on the wire).
uint8 REQUEST_SENT = 0
uint8 REQUEST_RECEIVED = 1
uint8 RESPONSE_SENT = 2
uint8 RESPONSE_RECEIVED = 3
uint8 event_type
builtin_interfaces/Time stamp
char[16] client_gid
int64 sequence_number
