"""The TOML spec language: reading files, sections, options, joints and units into a core Model."""
