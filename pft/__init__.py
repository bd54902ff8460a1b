"""pft: the running system around the two libraries.

The ``pft`` command line (:mod:`pft.cli`, one module per subcommand in :mod:`pft.commands`),
the Zenoh bus (:mod:`pft.bus`) and the wire codecs (:mod:`pft.codec`), the three services
(:mod:`pft.services`: learner, executor daemon, simulated robot), the simulated plant, its
disturbances and the 3D box-to-platform task (:mod:`pft.sim`), the demo (:mod:`pft.demo`) and
the disturbance-recovery harness (:mod:`pft.recovery`).

:mod:`learner` and :mod:`executor` are libraries that know nothing of this package; it imports
them, converts the learner's tube into the executor's tube contract and moves both over Zenoh.
Nothing imports :mod:`pft`.
"""
