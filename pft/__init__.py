"""pft: the running system around the two libraries.

- the ``pft`` command line: :mod:`pft.cli`, one module per subcommand in :mod:`pft.commands`;
- the Zenoh bus (:mod:`pft.bus`: keys and payload caps, session options, runtime helpers, the
  router) and the wire codecs of state, command and status (:mod:`pft.codec`);
- :mod:`pft.tubes`: a learned tube (:class:`learner.tube.Tube`) in the executor's tube contract
  (:class:`executor.tube.TubeSpec`);
- the three services (:mod:`pft.services`: the learner, the executor daemon, the simulated
  robot);
- simulation (:mod:`pft.sim`): the plant, the pushes applied to it and the 3D box-to-platform
  task with its scripted teleoperator;
- :mod:`pft.launcher`: the one way ``pft`` processes are started, watched and stopped (the
  demo, the system tests and the benchmarks use it);
- the demo (:mod:`pft.demo`, :mod:`pft.demo_settings`, :mod:`pft.demo_report`) and the
  disturbance-recovery harness (:mod:`pft.recovery`);
- :mod:`pft.errors`: :class:`~pft.errors.PftError`, the root of this package's errors.

:mod:`learner` and :mod:`executor` are libraries that know nothing of this package; it imports
them, converts the learner's tube into the executor's tube contract and moves both over Zenoh.
No library imports :mod:`pft`.
"""
