"""Real plants over Eclipse Zenoh: the rig protocol (``protocol``), an emulated rig that runs a simulator as
if it were hardware (``emulated``), the lab-side plant that drives a rig in real time (``remote``), and
discovery of online rigs (``directory``). See docs/rig-protocol.md."""
