"""One module per device protocol; each registers its scheme in ``devices.registry.BUILTIN``."""
