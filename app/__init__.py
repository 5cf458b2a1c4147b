"""tlight: a deferred renderer that evaluates the T diffuse-lighting encoding."""

__version__ = "0.1.0"
