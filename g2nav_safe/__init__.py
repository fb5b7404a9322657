"""g2nav-safe: a guarded, audited social navigation stack after G2-Nav."""

__version__ = "0.1.0"
