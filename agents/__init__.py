"""agents: learned residual policies on top of the scripted baselines, and the ``ftform``
command line.  Importing this package does not import torch or SB3."""
