"""Algorithm 2, InitialMPDemos: ``object_plan`` (OMPL in the object's configuration space),
``grasp`` (a grasp on the handle), ``ee_path`` (the object path through its forward kinematics to
an end-effector path), ``robot_path`` (a collision-checked joint path that follows it), ``demos``
(the whole algorithm, ``initial_mp_demos``, and the ``Demo``/``DemoSet`` data), ``demo_file``
(recorded demonstrations), and the planner's collision model (``collision``, ``scene``,
``mujoco_scene``, ``model``). ``planboot.plan_demos`` is the public entry point."""
