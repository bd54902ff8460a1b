"""The live 3D web view of a running system (``pft view``), a client of the bus like any other.

- :mod:`pft.view.feed`: the bus side: the newest state, status, tube, sim facts and
  liveliness of a robot (decoded on Zenoh's threads, never queued), and the controls it sends
  (environment, push, pause, tube);
- :mod:`pft.view.robot_mesh`: the robot as meshes per joint, from its URDF or a stick model;
- :mod:`pft.view.tube_mesh`: the tube's mean and ellipsoids, the executed path and its colours;
- :mod:`pft.view.app`: the viser server, its scene, panels and controls, drawn at a capped rate.

What the page shows and how to use it: ``docs/view.md``.
"""
