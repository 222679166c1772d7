"""The standard-library-only base every library may import: the one capped reader and atomic writer, signal deferral."""
