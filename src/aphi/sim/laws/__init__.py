"""The stages of the control laws beside IDA-PBC, one module per law
(:mod:`aphi.control.laws` says what a law declares; :mod:`aphi.sim.law_dispatch`, generated,
calls the one a vehicle flies)."""
