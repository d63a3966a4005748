"""The mission packages shipped with the runtime, each found by name through its entry point
(``alliance.missions``); see :mod:`alliance_net.missions`."""
