"""The bridge to a real robot: demonstrations in from ROS bags, plans and policies out as joint
trajectories, and Algorithm 1's rollouts through a robot interface (in-process or over the network).

Needs the ``robot`` extra (rosbags, pyzmq).
"""
