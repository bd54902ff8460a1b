"""The Zenoh bus shared by every ``pft`` process: key expressions, caps, sessions, liveliness.

``from pft import bus`` gives every public name of the package:

- :mod:`pft.bus.keys`: the key expressions (:class:`Keys`) and the payload caps
  (:data:`PAYLOAD_CAPS`, :func:`check_payload_size`);
- :mod:`pft.bus.session`: how a process joins the bus (:class:`BusOptions`, the shared CLI
  flags, :func:`make_config`, :func:`open_session`, :func:`loopback`);
- :mod:`pft.bus.runtime`: what it does there while it runs (:class:`StopFlag`, liveliness,
  stream publishers, :class:`RejectionLog`, the shared-memory scan of ``/proc``);
- :mod:`pft.bus.router`: :func:`run_router`;
- :mod:`pft.bus.errors`: :class:`BusError` (a :class:`pft.errors.PftError`) and its subclasses.

Key expressions, for a robot name such as ``athlete``:

=====================  ===========================  ============================================
key                    from -> to                   payload
=====================  ===========================  ============================================
``pft/<robot>/tube``         learner -> executor     tube JSON ``pft.tube/1`` (also a queryable)
``pft/<robot>/environment``  perception -> learner   environment JSON
``pft/<robot>/state``        robot -> executor       binary ``pft.state/1`` (pft.codec)
``pft/<robot>/command``      executor -> robot       binary ``pft.command/2`` (pft.codec)
``pft/<robot>/status``       executor -> anyone      JSON ``pft.status/1`` (pft.codec)
``pft/<robot>/disturb``      harness -> plant        push JSON (pft.sim.disturbance)
``pft/<robot>/sim``          simulator -> anyone     facts JSON ``pft.sim/1`` (also a queryable)
``pft/alive/<robot>/<role>`` every process           liveliness token (no payload)
=====================  ===========================  ============================================

Every receiver checks the payload size against :data:`PAYLOAD_CAPS` before decoding, so a
runaway publisher cannot make a controller parse megabytes at its control rate. What happens
to a message over a cap, or over the transport's limit: ``docs/bus.md``.
"""

from pft.bus.errors import BusConfigError, BusError, Interrupted, InvalidName, PayloadTooLarge
from pft.bus.keys import PAYLOAD_CAPS, PREFIX, ROLES, TOPICS, Keys, check_payload_size
from pft.bus.router import run_router
from pft.bus.runtime import (
    RejectionLog,
    StopFlag,
    alive_roles,
    declare_stream_publisher,
    shared_memory_kib,
    wait_alive,
)
from pft.bus.session import (
    ENDPOINT_PROTOCOLS,
    MAX_MESSAGE_KEY,
    MODES,
    SCOUTING_DELAY_KEY,
    SHARED_MEMORY_KEY,
    BusOptions,
    Mode,
    add_bus_arguments,
    bus_defaults,
    free_tcp_port,
    loopback,
    make_config,
    max_message_size,
    open_session,
    options_from_args,
    validate_endpoint,
)

__all__ = [
    "ENDPOINT_PROTOCOLS",
    "MAX_MESSAGE_KEY",
    "MODES",
    "PAYLOAD_CAPS",
    "PREFIX",
    "ROLES",
    "SCOUTING_DELAY_KEY",
    "SHARED_MEMORY_KEY",
    "TOPICS",
    "BusConfigError",
    "BusError",
    "BusOptions",
    "Interrupted",
    "InvalidName",
    "Keys",
    "Mode",
    "PayloadTooLarge",
    "RejectionLog",
    "StopFlag",
    "add_bus_arguments",
    "alive_roles",
    "bus_defaults",
    "check_payload_size",
    "declare_stream_publisher",
    "free_tcp_port",
    "loopback",
    "make_config",
    "max_message_size",
    "open_session",
    "options_from_args",
    "run_router",
    "shared_memory_kib",
    "validate_endpoint",
    "wait_alive",
]
