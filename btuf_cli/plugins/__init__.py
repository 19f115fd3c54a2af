"""Plugins: the registry of skills, conditions, simulators and scenes (pluggy), its hooks, and btuf's own built-in plugin."""
