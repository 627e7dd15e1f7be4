"""Algorithm 2, InitialMPDemos: ``object_plan`` (OMPL in the object's configuration space),
``grasp`` (a grasp on the handle), ``ee_path`` (the object path through its forward kinematics to
an end-effector path), ``robot_path`` (a collision-checked joint path that follows it, built from
``ompl_planner``, ``ik_follower`` and ``retime``; ``reach`` and ``diagnosis`` say why a reach fails),
``demos`` (the whole algorithm, ``initial_mp_demos``, ``approach = "auto"``'s ``choose_approach``,
and the ``Demo``/``DemoSet`` data), ``demo_file`` (recorded demonstrations), and the planner's
collision model (``collision``, ``scene``, ``mujoco_scene``, ``model``). ``planboot.plan_demos`` is
the public entry point."""
