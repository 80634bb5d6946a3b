rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 30089600000
  files:
  - duration:
      nanoseconds: 30089600000
    message_count: 3788
    path: freiburg1_xyz_mcap.mcap
    starting_time:
      nanoseconds_since_epoch: 1305031098665900000
  message_count: 3788
  relative_file_paths:
  - freiburg1_xyz_mcap.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1305031098665900000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 3000
    topic_metadata:
      name: /groundtruth
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 788
    topic_metadata:
      name: /rgbdslam
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  version: 9
