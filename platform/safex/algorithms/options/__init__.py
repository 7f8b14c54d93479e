"""Variational option discovery (thesis ch. 4): VALOR, VIC and DIAYN.

A context c drawn per episode conditions a recurrent policy; a decoder learns to tell c
from the trajectory, and the policy is rewarded for being told apart. `algorithm` holds the
registered algorithms, `decoders` the three decoders, `episodes` how complete episodes are
cut from the worker chunks, `curriculum` the context curriculum of eq. 4.5.
"""
