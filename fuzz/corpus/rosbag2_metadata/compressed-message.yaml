rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: MESSAGE
  custom_data: null
  duration:
    nanoseconds: 3900000
  files:
  - duration:
      nanoseconds: 3900000
    message_count: 9
    path: bag_0.db3
    starting_time:
      nanoseconds_since_epoch: 1700000000000100000
  message_count: 9
  relative_file_paths:
  - bag_0.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000100000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /alc/perception
      offered_qos_profiles: []
      serialization_format: cdr
      type: alc_msgs/msg/LanePerception
      type_description_hash: 
        RIHS01_3759fd9b634707b991b494e484ca69f039aabb42d9fb1360c02ee7c96d1228ca
  - message_count: 1
    topic_metadata:
      name: /alc/vehicle_state
      offered_qos_profiles: []
      serialization_format: cdr
      type: alc_msgs/msg/VehicleState
      type_description_hash: 
        RIHS01_d10eb9a0c38554af289304c6b8af84825ddbd99e32af6f65befe23e1f9b7d01d
  - message_count: 1
    topic_metadata:
      name: /alc/pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1
    topic_metadata:
      name: /alc/control
      offered_qos_profiles: []
      serialization_format: cdr
      type: alc_msgs/msg/LateralControl
      type_description_hash: 
        RIHS01_ba6a209e7f3df1ce84d62e46600a7475856e6d4a4aff334266e77415a5ea993e
  - message_count: 1
    topic_metadata:
      name: /alc/plan
      offered_qos_profiles: []
      serialization_format: cdr
      type: alc_msgs/msg/LanePlan
      type_description_hash: 
        RIHS01_a94f275ebeb8672f9924d0b2fc227236b19374870f9e8094ffcf9e5d94c51834
  - message_count: 1
    topic_metadata:
      name: /alc/ground_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: alc_msgs/msg/GroundTruth
      type_description_hash: 
        RIHS01_d7b39869bb0a4a56921d52dd7ebba82a49ca6f5d15181c5d990eae8e277cc260
  - message_count: 1
    topic_metadata:
      name: /camera/front/image
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CompressedImage
      type_description_hash: 
        RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a
  - message_count: 1
    topic_metadata:
      name: /camera/front/info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 1
    topic_metadata:
      name: /alc/odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  version: 9
