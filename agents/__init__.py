# the kernel modules of this package run compiled when their build is current (swarm/kernel.py)
from swarm.kernel import guard

guard(__name__, __path__[0])
