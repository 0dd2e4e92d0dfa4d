"""mortar: plan, simulate and fly a heterogeneous robot team that builds a brick wall."""

__version__ = "0.1.0"
