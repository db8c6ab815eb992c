"""Ingest: sensor orientation logs and robot joint recordings into demonstrations (paper 3.1).

Readers (:mod:`.xsens`, :mod:`.mvnx`, :mod:`.rosbag` with :mod:`.poses` and
:mod:`.imuraw` (bulk Imu decoding), :mod:`.csvfmt`, :mod:`.xsensdot`,
:mod:`.apdm`, :mod:`.bvh`) turn files into
:class:`~.streams.OrientationStream` or :class:`~.streams.JointStream`, long
streams bounded by :mod:`.decimation`, several files read at once by
:mod:`.parallel`;
:mod:`.jointnames` names a joint log's joints, :mod:`.opensense` reads sensor
maps and :mod:`.inspect` describes a file before ingesting it;
:mod:`.skeleton` reads the sensor-to-segment and joint mapping;
:mod:`.joint_angles` holds the maths (alignment, calibration, Cardan angles);
:func:`.pipeline.ingest` chains them into a
:class:`~gesturecli.demonstration.Demonstration`. See ``docs/ingest.md``.
"""
