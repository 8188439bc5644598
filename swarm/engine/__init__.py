# the in-process loop runs compiled when its build is current (swarm/kernel.py)
from swarm.kernel import guard

guard(__name__, __path__[0])
