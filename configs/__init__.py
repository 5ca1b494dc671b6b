"""The shipped default configs (TOML, udev rules), installed with the package as data.

Read them through :data:`common.configfile.CONFIG_DIR`, which works from a checkout and from
an installed wheel alike.
"""
