"""swarm: attractor-dynamics formation control (Monteiro & Bicho 2010) as a distributed swarm."""

__version__ = "0.2.0"  # pyproject.toml reads it from here
