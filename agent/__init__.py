"""Everything that needs no EEG: gridworld, features, ErrP models, RL and IRL.

Pure numpy, no threads; randomness only through an explicit ``numpy.random.Generator``.
This package never imports ``decoder`` or ``app``.
"""
