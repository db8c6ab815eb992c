"""Sample data: ten basketball officials' signals recorded as the paper records them (3.1-3.3).

* :mod:`.gestures` - the ten gestures as keyframe tables of the 16 robot
  joint angles, interpolated into smooth human-like profiles;
* :mod:`.variation` - what changes from one demonstration to the next
  (timing, amplitude, posture), and the kinesthetic version of a gesture
  (arms only, joints moved one after the other, encoder quantisation);
* :mod:`.recording` - what the motion sensors (mounting, noise) and the
  robot's encoders measure;
* :mod:`.writers` - the real file formats: ROS 2 and ROS 1 bags of
  ``sensor_msgs/Imu`` and ``sensor_msgs/JointState``, Xsens MT Manager
  exports;
* :mod:`.generate` - the whole ``sample_data/`` folder from a seed
  (``gesturecli sample-data``);

See ``docs/sample-data.md``.
"""
