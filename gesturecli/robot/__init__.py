"""The robot: a HOAP-3-like upper body, its kinematics and headless rendering (paper 3.1, 3.3, Fig. 7).

* :mod:`gesturecli.robot.hoap3_model` -- the dimensions, joint axes and limits of the shipped
  model, and the generator of ``gesturecli/data/robot/hoap3_upper.urdf``.
* :mod:`gesturecli.robot.urdf` -- locating the shipped URDF, joint limits parsed from any URDF,
  joint-map files (TOML) and the mapping of gesturecli joint angles onto a robot's joints.
* :mod:`gesturecli.robot.simulation` -- clamping to joint limits (pure numpy) and a small PyBullet
  ``DIRECT`` simulation for postures and forward kinematics.
* :mod:`gesturecli.robot.motion` -- reading what to play (a model, a trajectory, a demonstration)
  and resampling it to animation frames.
* :mod:`gesturecli.robot.render` -- camera, TinyRenderer frames, GIF / MP4 / PNG writers and the
  ``gesturecli render`` pipeline.
* :mod:`gesturecli.robot.hand_paths` -- hand paths in Cartesian space as CSV and as a 3-D plot.

Only :mod:`~gesturecli.robot.simulation` and :mod:`~gesturecli.robot.render` need PyBullet, and
they import it on first use.
"""
