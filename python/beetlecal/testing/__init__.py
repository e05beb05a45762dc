"""Test oracles: independent numpy/scipy implementations that share no code with the core, so
that agreement with them means something (:mod:`beetlecal.testing.reference`, also importable
as ``beetlecal.reference``)."""
