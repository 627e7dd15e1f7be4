"""What the planner knows of the robot and the object: ``urdf`` (parsing), ``robot`` (forward
kinematics and Jacobians), ``ik`` (inverse kinematics), ``object_model`` (the object's forward
kinematics to the grasp frame, and the noise model of an estimated object)."""
