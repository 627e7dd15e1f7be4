"""The bridge to a real robot: demonstrations in from ROS bags, plans and policies out as joint
trajectories, and Algorithm 1's rollouts through a robot interface (in-process or over the network).

``robot.bags``: ROS bags (ROS 1 ``.bag``, ROS 2 directories, ``.mcap``) read into demonstrations
of a task's arm, for ``planboot demo import`` and ``--init demo:BAG``.

Needs the ``robot`` extra (rosbags, pyzmq).
"""
