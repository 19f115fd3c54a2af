"""btuf: build and adapt robot behaviour trees step by step (the Behaviour Tree Update Framework)."""

__version__ = "0.1.0"
